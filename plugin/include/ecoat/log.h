// ecoat/log.h — levelled logging to standard error.
#pragma once

#include <string>
#include <string_view>

#include "ecoat/result.h"

namespace ecoat {

enum class LogLevel { debug = 0, info = 1, warning = 2, error = 3, quiet = 4 };

/// Decodes "debug", "info", "warning", "error" or "quiet"; fails with the allowed set.
Result<LogLevel> parse_log_level(std::string_view name);

/// Messages below this level are dropped. Default: info; ECOAT_LOG_LEVEL
/// (debug, info, warning, error, quiet) in the environment overrides it.
/// Lines read "ecoat: LEVEL: message"; with ECOAT_LOG_FORMAT=json in the
/// environment (what the add-on sets) each is one JSON object instead,
/// {"level": ..., "message": ...}, and a progress line also carries
/// "progress": {"what": ..., "done": k, "total": n}.
void set_log_level(LogLevel level);
LogLevel log_level();
void log(LogLevel level, std::string_view message);

inline void log_debug(std::string_view m)
{
    log(LogLevel::debug, m);
}
inline void log_info(std::string_view m)
{
    log(LogLevel::info, m);
}
inline void log_warning(std::string_view m)
{
    log(LogLevel::warning, m);
}
inline void log_error(std::string_view m)
{
    log(LogLevel::error, m);
}

/// Reports progress of a long job at most every few percent, at info level
/// (in JSON lines with its numbers, see above).
class Progress {
public:
    Progress(std::string_view what, long total);
    void step(long done);

private:
    std::string what_;
    long total_;
    int last_percent_ = -1;
};

}  // namespace ecoat
