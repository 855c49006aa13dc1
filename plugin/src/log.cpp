#include "ecoat/log.h"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>

namespace ecoat {

namespace {

LogLevel level_from_environment()
{
    const char* env = std::getenv("ECOAT_LOG_LEVEL");
    if (!env) return LogLevel::info;
    std::string v(env);
    if (v == "debug") return LogLevel::debug;
    if (v == "warning") return LogLevel::warning;
    if (v == "error") return LogLevel::error;
    if (v == "quiet") return LogLevel::quiet;
    return LogLevel::info;
}

std::atomic<int>& current_level()
{
    static std::atomic<int> level{static_cast<int>(level_from_environment())};
    return level;
}

std::mutex& log_mutex()
{
    static std::mutex m;
    return m;
}

const char* level_tag(LogLevel l)
{
    switch (l) {
        case LogLevel::debug:
            return "debug";
        case LogLevel::info:
            return "info";
        case LogLevel::warning:
            return "warning";
        case LogLevel::error:
            return "error";
        case LogLevel::quiet:
            return "";
    }
    return "";
}

}  // namespace

void set_log_level(LogLevel level)
{
    current_level().store(static_cast<int>(level));
}
LogLevel log_level()
{
    return static_cast<LogLevel>(current_level().load());
}

void log(LogLevel level, std::string_view message)
{
    if (level == LogLevel::quiet || static_cast<int>(level) < current_level().load()) return;
    std::lock_guard<std::mutex> lock(log_mutex());
    std::fprintf(stderr, "ecoat: %s: %.*s\n", level_tag(level), static_cast<int>(message.size()),
                 message.data());
}

Progress::Progress(std::string_view what, long total) : what_(what), total_(total) {}

void Progress::step(long done)
{
    if (total_ <= 0) return;
    int percent = static_cast<int>(100 * done / total_);
    if (percent / 10 == last_percent_ / 10 && done != total_) return;
    last_percent_ = percent;
    log_info(what_ + ": " + std::to_string(percent) + "% (" + std::to_string(done) + "/" +
             std::to_string(total_) + ")");
}

}  // namespace ecoat
