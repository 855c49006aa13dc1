#include "command.h"

#include "ecoat/log.h"

namespace ecoat::cli {

int fail(const std::string& message, int code)
{
    log_error(message);
    return code;
}

}  // namespace ecoat::cli
