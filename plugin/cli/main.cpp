// The `ecoat` command line. Each subcommand is a Command (command.h) in the
// file of its kind; this file only parses the command line and runs the one
// chosen. Failures become a message on standard error and an exit code:
// 1 for a failed operation (bad file, write error), 2 for a bad option.
#include <OpenImageIO/imageio.h>
#include <CLI/CLI.hpp>

#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <string>
#include <thread>
#include <vector>

#include "command.h"
#include "ecoat/atomic_file.h"
#include "ecoat/log.h"
#include "ecoat/text.h"

namespace {

// A file-size limit (RLIMIT_FSIZE) makes a write fail with EFBIG, which the
// writer reports, instead of killing the process. SIGTERM, SIGINT and SIGHUP
// are taken by one thread, before any other starts, so that the temporaries
// of the writes under way are removed (ecoat/atomic_file.h) before the exit
// with the signal's usual status.
void handle_signals()
{
    ::signal(SIGXFSZ, SIG_IGN);
    static sigset_t stops;
    sigemptyset(&stops);
    for (int sig : {SIGTERM, SIGINT, SIGHUP}) sigaddset(&stops, sig);
    if (pthread_sigmask(SIG_BLOCK, &stops, nullptr) != 0) return;
    std::thread([] {
        int sig = 0;
        if (sigwait(&stops, &sig) != 0) return;
        const ecoat::StopReport report = ecoat::remove_registered_temporaries();
        std::string said = std::string("stopped by ") + (sig == SIGTERM  ? "SIGTERM"
                                                         : sig == SIGINT ? "SIGINT"
                                                                         : "SIGHUP");
        // What a stop leaves: each output is the new one (placed whole
        // before it) or as it was, never half of either.
        for (size_t k = 0; k < report.placed.size(); ++k)
            said += (k ? ", '" : " after '") + report.placed[k] + "'";
        if (!report.placed.empty())
            said += report.placed.size() == 1 ? " had been written whole (it is the new one)"
                                              : " had been written whole (they are the new ones)";
        if (report.removed > 0 && !report.placed.empty())
            said += "; what was being written or taken out of the earlier output was removed";
        else if (report.removed > 0)
            said += "; the files being written were removed, the earlier ones left as they were";
        else if (report.placed.empty())
            said += "; no file had been written";
        ecoat::log_error(said);
        ::_exit(128 + sig);
    }).detach();
}

// Every value of every option and argument, once for all (numbers are parsed
// by CLI11 or by the commands from text): never empty, UTF-8 (a file name
// that is not would reach a manifest, a table or a message as bytes no
// reader takes), and no number in it (alone or among commas: "nan", "inf,0",
// "1e999") that is not finite. Range checks stay with each option.
void check_values(CLI::App* app)
{
    static const CLI::Validator finite(
        [](std::string& value) -> std::string {
            if (value.empty()) return "an empty value";
            if (const std::string shown = ecoat::not_utf8(value); !shown.empty())
                return "the name '" + shown + "' is not UTF-8 text; rename the file or folder";
            size_t start = 0;
            while (start <= value.size()) {
                size_t stop = value.find(',', start);
                if (stop == std::string::npos) stop = value.size();
                const std::string piece = value.substr(start, stop - start);
                char* end = nullptr;
                const double x = std::strtod(piece.c_str(), &end);
                if (!piece.empty() && end && *end == '\0' && !std::isfinite(x))
                    return "'" + value + "' is not a finite number";
                start = stop + 1;
            }
            return {};
        },
        "", "FINITE");
    for (CLI::Option* opt : app->get_options())
        if (opt->get_expected_min() > 0) opt->check(finite);
    for (CLI::App* sub : app->get_subcommands([](CLI::App*) { return true; })) check_values(sub);
}

}  // namespace

int main(int argc, char** argv)
{
    using namespace ecoat;
    handle_signals();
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
    check_values(&app);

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
            if (*apps[k]) {
                const int code = commands[k]->run();
                // Told to stop: the command may have failed on the files the
                // signal thread removed; that thread ends the process with
                // the signal's status, not this failure's.
                while (stop_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
                return code;
            }
    } catch (const std::exception& e) {
        return cli::fail("unexpected failure: " + ecoat::error_text(e));
    }
    return 2;
}
