// import_commands.cpp — the acquisition commands (none yet).
#include "command.h"

namespace ecoat::cli {

void add_import_commands(Commands&) {}

}  // namespace ecoat::cli
