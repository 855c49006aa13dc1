#include "ecoat/atomic_file.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <random>
#include <set>
#include <vector>

namespace ecoat {

namespace fs = std::filesystem;

namespace {

constexpr const char* kTempTag = ".ecoat-";

std::string errno_text(int e)
{
    return std::strerror(e);
}

// A random suffix: unique enough with the pid beside it, and retried on a clash.
std::string random_suffix()
{
    static std::atomic<unsigned> counter{0};
    std::random_device rd;
    std::mt19937_64 rng((std::uint64_t(rd()) << 32) ^ std::uint64_t(rd()) ^
                        std::uint64_t(std::chrono::steady_clock::now().time_since_epoch().count()) ^
                        (std::uint64_t(counter.fetch_add(1)) << 48));
    static const char alphabet[] = "abcdefghijklmnopqrstuvwxyz0123456789";
    std::string s(8, 'x');
    for (char& c : s) c = alphabet[rng() % (sizeof alphabet - 1)];
    return s;
}

mode_t file_mode()
{
    const mode_t mask = ::umask(0);
    ::umask(mask);
    return mode_t(0666) & ~mask;
}

}  // namespace

std::string temporary_name_for(const std::string& target)
{
    const fs::path p(target);
    std::string name = p.filename().string();
    if (name.empty() || name == "." || name == "..") name = "out";
    return (p.parent_path() / ("." + name + kTempTag + std::to_string(::getpid()) + "-" + random_suffix()))
        .string();
}

bool is_stale_temporary(const std::string& name)
{
    // ".NAME.ecoat-PID-XXXXXXXX"
    if (name.size() < 2 || name[0] != '.') return false;
    const size_t tag = name.rfind(kTempTag);
    if (tag == std::string::npos || tag == 0) return false;
    const std::string rest = name.substr(tag + std::strlen(kTempTag));
    const size_t dash = rest.find('-');
    if (dash == std::string::npos || dash == 0 || rest.size() - dash - 1 != 8) return false;
    const std::string pid = rest.substr(0, dash);
    if (pid.find_first_not_of("0123456789") != std::string::npos || pid.size() > 9) return false;
    const long id = std::strtol(pid.c_str(), nullptr, 10);
    return id != ::getpid() && ::kill(pid_t(id), 0) != 0 && errno == ESRCH;
}

namespace {

std::mutex& registry_mutex()
{
    static std::mutex m;
    return m;
}

std::set<std::string>& registry()
{
    static std::set<std::string> r;
    return r;
}

// Set once the process is told to stop: a temporary registered after that
// (a writer thread that was between making it and registering it) is
// removed at once.
bool& stopping()
{
    static bool s = false;
    return s;
}

void remove_path(const std::string& p)
{
    std::error_code ec;
    // Several passes: a writer thread may add a file while one runs.
    for (int pass = 0; pass < 3 && fs::exists(fs::symlink_status(p, ec)); ++pass) fs::remove_all(p, ec);
}

}  // namespace

void register_temporary(const fs::path& path)
{
    std::lock_guard<std::mutex> lock(registry_mutex());
    if (stopping())
        remove_path(path.string());
    else
        registry().insert(path.string());
}

void unregister_temporary(const fs::path& path)
{
    std::lock_guard<std::mutex> lock(registry_mutex());
    registry().erase(path.string());
}

bool stop_requested()
{
    std::lock_guard<std::mutex> lock(registry_mutex());
    return stopping();
}

void remove_registered_temporaries()
{
    std::lock_guard<std::mutex> lock(registry_mutex());
    stopping() = true;
    for (const auto& p : registry()) remove_path(p);
    registry().clear();
}

std::string input_file_problem(const std::string& path)
{
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (fs::is_directory(st)) return "it is a folder";
    if (!fs::exists(st))
        return ec && ec != std::errc::no_such_file_or_directory ? ec.message() : "no such file";
    if (!fs::is_regular_file(st)) return "not a regular file";
    return {};
}

void remove_stale_temporaries(const fs::path& target)
{
    const fs::path folder = target.parent_path().empty() ? fs::path(".") : target.parent_path();
    std::string prefix = ".";  // (not "." + string: GCC 12 warns falsely, -Wrestrict)
    prefix += target.filename().string();
    prefix += kTempTag;
    std::error_code ec;
    std::vector<fs::path> stale;
    for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string name = it->path().filename().string();
        if (name.rfind(prefix, 0) == 0 && is_stale_temporary(name)) stale.push_back(it->path());
    }
    for (const auto& p : stale) fs::remove_all(p, ec);
}

Status place_folder(const fs::path& built, const fs::path& target, const std::string& last,
                    const std::function<void(const fs::path&)>& remove_old)
{
    std::error_code ec;
    const std::string failed = "cannot move the result into '" + target.string() + "': ";
    const fs::file_status st = fs::symlink_status(target, ec);
    if (!fs::exists(st)) {
        fs::rename(built, target, ec);
        if (ec) return Status::failure(failed + ec.message());
        return {};
    }
    if (fs::is_directory(st) && fs::is_empty(target, ec)) {
        std::vector<fs::path> entries;
        for (fs::directory_iterator it(built, ec), end; !ec && it != end; it.increment(ec))
            if (it->path().filename() != last) entries.push_back(it->path());
        if (!last.empty() && fs::exists(built / last, ec)) entries.push_back(built / last);
        for (const auto& e : entries) {
            fs::rename(e, target / e.filename(), ec);
            if (ec) return Status::failure(failed + ec.message());
        }
        fs::remove(built, ec);
        return {};
    }
    if (::renameat2(AT_FDCWD, built.c_str(), AT_FDCWD, target.c_str(), RENAME_EXCHANGE) != 0)
        return Status::failure(failed + errno_text(errno));
    remove_old(built);
    return {};
}

struct AtomicFile::State {
    std::string target, folder, named;  // named: the temporary's name, if it has one
    int fd = -1;
    bool committed = false;
    std::string error;
    long long end = 0;

    ~State()
    {
        if (fd >= 0) ::close(fd);
        if (!committed && !named.empty()) {
            ::unlink(named.c_str());
            unregister_temporary(named);
        }
    }
};

AtomicFile::AtomicFile(std::unique_ptr<State> s) : s_(std::move(s)) {}
AtomicFile::AtomicFile(AtomicFile&& other) noexcept = default;
AtomicFile& AtomicFile::operator=(AtomicFile&& other) noexcept = default;
AtomicFile::~AtomicFile() = default;

Result<AtomicFile> AtomicFile::open(const std::string& target)
{
    using R = Result<AtomicFile>;
    auto s = std::make_unique<State>();
    s->target = target;
    const fs::path p(target);
    if (p.filename().empty() || p.filename() == "." || p.filename() == "..")
        return R::failure("cannot write '" + target + "': not a file name");
    s->folder = p.parent_path().empty() ? std::string(".") : p.parent_path().string();
    s->fd = ::open(s->folder.c_str(), O_TMPFILE | O_WRONLY | O_CLOEXEC, file_mode());
    if (s->fd < 0 && (errno == EOPNOTSUPP || errno == EISDIR || errno == EINVAL)) {
        // No unnamed files here: a unique name, removed on failure.
        for (int attempt = 0; attempt < 16 && s->fd < 0; ++attempt) {
            s->named = temporary_name_for(target);
            register_temporary(s->named);
            s->fd = ::open(s->named.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, file_mode());
            if (s->fd < 0) unregister_temporary(s->named);
            if (s->fd < 0 && errno != EEXIST) break;
        }
        if (s->fd < 0) s->named.clear();
    }
    if (s->fd < 0) {
        const int e = errno;
        std::error_code ec;
        if (!fs::is_directory(s->folder, ec))
            return R::failure("cannot write '" + target + "': the folder '" + s->folder + "' does not exist");
        return R::failure("cannot write '" + target + "': " + errno_text(e));
    }
    return AtomicFile(std::move(s));
}

Status AtomicFile::pwrite(const void* data, size_t size, long long offset)
{
    if (!s_->error.empty()) return Status::failure(s_->error);
    const char* p = static_cast<const char*>(data);
    size_t done = 0;
    while (done < size) {
        const ssize_t n = ::pwrite(s_->fd, p + done, size - done, off_t(offset + (long long)done));
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            fail(n < 0 ? errno_text(errno) : "nothing written");
            return Status::failure(s_->error);
        }
        done += size_t(n);
    }
    s_->end = std::max(s_->end, offset + (long long)size);
    return {};
}

Status AtomicFile::write(std::string_view bytes)
{
    return pwrite(bytes.data(), bytes.size(), s_->end);
}

void AtomicFile::fail(const std::string& why)
{
    if (s_->error.empty()) s_->error = "cannot write '" + s_->target + "': " + why;
}

bool AtomicFile::failed() const
{
    return !s_->error.empty();
}
long long AtomicFile::size() const
{
    return s_->end;
}
const std::string& AtomicFile::target() const
{
    return s_->target;
}

Status AtomicFile::commit()
{
    State& s = *s_;
    if (!s.error.empty()) return Status::failure(s.error);
    if (s.committed) return Status::failure("cannot write '" + s.target + "': written twice");
    auto failed = [&](const std::string& why) {
        fail(why);
        return Status::failure(s.error);
    };
    if (::fsync(s.fd) != 0) return failed(errno_text(errno));
    if (s.named.empty()) {
        // Name the unnamed file, under a unique temporary name first: linkat
        // cannot replace the target.
        const std::string proc = "/proc/self/fd/" + std::to_string(s.fd);
        for (int attempt = 0; attempt < 16; ++attempt) {
            const std::string name = temporary_name_for(s.target);
            register_temporary(name);
            if (::linkat(AT_FDCWD, proc.c_str(), AT_FDCWD, name.c_str(), AT_SYMLINK_FOLLOW) == 0) {
                s.named = name;
                break;
            }
            const int e = errno;
            unregister_temporary(name);
            if (e != EEXIST) return failed(errno_text(e));
        }
        if (s.named.empty()) return failed("no free temporary name");
    }
    const int fd = s.fd;
    s.fd = -1;
    if (::close(fd) != 0) return failed(errno_text(errno));
    if (::rename(s.named.c_str(), s.target.c_str()) != 0) {
        const int e = errno;
        std::error_code ec;
        if (fs::is_directory(s.target, ec)) return failed("it is a folder");
        return failed(errno_text(e));
    }
    s.committed = true;
    unregister_temporary(s.named);
    // The rename itself made durable.
    const int dir = ::open(s.folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dir >= 0) {
        ::fsync(dir);
        ::close(dir);
    }
    return {};
}

Status write_file_atomically(const std::string& target, std::string_view bytes)
{
    auto f = AtomicFile::open(target);
    if (!f) return Status::failure(f.error());
    if (Status st = f->write(bytes); !st) return st;
    return f->commit();
}

}  // namespace ecoat
