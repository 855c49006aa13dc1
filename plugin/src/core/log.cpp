#include "ecoat/log.h"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>

namespace ecoat {

namespace {

constexpr std::pair<const char*, LogLevel> kLevelNames[] = {{"debug", LogLevel::debug},
                                                            {"info", LogLevel::info},
                                                            {"warning", LogLevel::warning},
                                                            {"error", LogLevel::error},
                                                            {"quiet", LogLevel::quiet}};

LogLevel level_from_environment()
{
    const char* env = std::getenv("ECOAT_LOG_LEVEL");
    if (!env) return LogLevel::info;
    auto level = parse_log_level(env);
    return level ? *level : LogLevel::info;
}

std::atomic<int>& current_level()
{
    static std::atomic<int> level{static_cast<int>(level_from_environment())};
    return level;
}

bool json_lines()
{
    static const bool json = [] {
        const char* env = std::getenv("ECOAT_LOG_FORMAT");
        return env && std::string_view(env) == "json";
    }();
    return json;
}

std::mutex& log_mutex()
{
    static std::mutex m;
    return m;
}

const char* level_tag(LogLevel l)
{
    for (const auto& [name, level] : kLevelNames)
        if (level == l) return name;
    return "";
}

}  // namespace

Result<LogLevel> parse_log_level(std::string_view name)
{
    for (const auto& [n, level] : kLevelNames)
        if (name == n) return level;
    return Result<LogLevel>::failure("unknown log level '" + std::string(name) +
                                     "' (debug, info, warning, error, quiet)");
}

void set_log_level(LogLevel level)
{
    current_level().store(static_cast<int>(level));
}
LogLevel log_level()
{
    return static_cast<LogLevel>(current_level().load());
}

namespace {

void emit(LogLevel level, std::string_view message, const nlohmann::json* progress)
{
    if (level == LogLevel::quiet || static_cast<int>(level) < current_level().load()) return;
    std::string line;
    if (json_lines()) {
        nlohmann::json j = {{"level", level_tag(level)}, {"message", message}};
        if (progress) j["progress"] = *progress;
        line = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    } else {
        line = std::string("ecoat: ") + level_tag(level) + ": " + std::string(message);
    }
    std::lock_guard<std::mutex> lock(log_mutex());
    std::fprintf(stderr, "%s\n", line.c_str());
}

}  // namespace

void log(LogLevel level, std::string_view message)
{
    emit(level, message, nullptr);
}

Progress::Progress(std::string_view what, long total) : what_(what), total_(total) {}

void Progress::step(long done)
{
    if (total_ <= 0) return;
    int percent = static_cast<int>(100 * done / total_);
    if (percent / 10 == last_percent_ / 10 && done != total_) return;
    last_percent_ = percent;
    const nlohmann::json progress = {{"what", what_}, {"done", done}, {"total", total_}};
    emit(LogLevel::info,
         what_ + ": " + std::to_string(percent) + "% (" + std::to_string(done) + "/" +
             std::to_string(total_) + ")",
         &progress);
}

}  // namespace ecoat
