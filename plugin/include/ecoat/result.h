// ecoat/result.h — errors travel as values, never as exceptions across the API.
#pragma once

#include <optional>
#include <string>
#include <utility>

namespace ecoat {

/// A value or the message that says why there is none. Messages name the file
/// or option at fault and what is wrong with it, ready to show to a user.
template <class T>
class [[nodiscard]] Result {
public:
    Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
    static Result failure(std::string message)
    {
        Result r;
        r.error_ = std::move(message);
        return r;
    }
    /// A failure caused by a wrong option or parameter of the caller (the
    /// command line turns it into exit code 2, other failures into 1).
    static Result invalid(std::string message)
    {
        Result r = failure(std::move(message));
        r.invalid_ = true;
        return r;
    }
    bool ok() const { return value_.has_value(); }
    explicit operator bool() const { return ok(); }
    const std::string& error() const { return error_; }
    bool invalid_argument() const { return invalid_; }
    T& operator*() { return *value_; }
    const T& operator*() const { return *value_; }
    T* operator->() { return &*value_; }
    const T* operator->() const { return &*value_; }
    T take() { return std::move(*value_); }

private:
    Result() = default;
    std::optional<T> value_;
    std::string error_;
    bool invalid_ = false;
};

/// Success or a message, for operations without a value.
class [[nodiscard]] Status {
public:
    Status() = default;
    static Status failure(std::string message)
    {
        Status s;
        s.error_ = std::move(message);
        s.failed_ = true;
        return s;
    }
    /// A failure caused by a wrong option or parameter (see Result::invalid).
    static Status invalid(std::string message)
    {
        Status s = failure(std::move(message));
        s.invalid_ = true;
        return s;
    }
    bool ok() const { return !failed_; }
    explicit operator bool() const { return ok(); }
    const std::string& error() const { return error_; }
    bool invalid_argument() const { return invalid_; }

private:
    std::string error_;
    bool failed_ = false;
    bool invalid_ = false;
};

}  // namespace ecoat
