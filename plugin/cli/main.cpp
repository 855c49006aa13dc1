// The `ecoat` command line. Each subcommand is a Command (command.h) in the
// file of its kind; this file only parses the command line and runs the one
// chosen. Failures become a message on standard error and an exit code:
// 1 for a failed operation (bad file, write error), 2 for a bad option.
#include <OpenImageIO/imageio.h>
#include <CLI/CLI.hpp>

#include <exception>
#include <string>
#include <vector>

#include "command.h"
#include "ecoat/log.h"

int main(int argc, char** argv)
{
    using namespace ecoat;
    CLI::App app{"ecoat: measured effect coatings for Cycles"};
    app.require_subcommand(1);
    // The version, and the OpenImageIO this binary runs with (the extension
    // carries its own: docs/packaging.md).
    const int oiio = OIIO::openimageio_version();
    app.set_version_flag(
        "--version", std::string("ecoat ") + ECOAT_VERSION + " (OpenImageIO " + std::to_string(oiio / 10000) +
                         "." + std::to_string(oiio / 100 % 100) + "." + std::to_string(oiio % 100) + ")");
    std::string log_level;
    app.add_option("--log-level", log_level, "debug, info, warning, error, quiet");
    // Options a subcommand does not know go to its parent, so that the global
    // --log-level may also follow the subcommand (`ecoat synth --log-level
    // debug ...`). Subcommands inherit this setting when they are added.
    app.fallthrough();

    cli::Commands commands;
    cli::add_dataset_commands(commands);
    cli::add_analysis_commands(commands);
    cli::add_import_commands(commands);
    cli::add_world_commands(commands);
    std::vector<CLI::App*> apps;
    for (auto& c : commands) apps.push_back(c->add_to(app));

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e) == 0 ? 0 : 2;
    }
    if (!log_level.empty()) {
        auto level = parse_log_level(log_level);
        if (!level) return cli::fail("option --log-level: " + level.error(), 2);
        set_log_level(*level);
    }
    try {
        for (size_t k = 0; k < commands.size(); ++k)
            if (*apps[k]) return commands[k]->run();
    } catch (const std::exception& e) {
        return cli::fail(std::string("unexpected failure: ") + e.what());
    }
    return 2;
}
