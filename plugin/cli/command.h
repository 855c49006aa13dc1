// command.h — one subcommand of the `ecoat` command line.
//
// Each subcommand is a class in its own file under plugin/cli/: it adds its
// options to the application and runs one library call. It never exits the
// process; run() returns the exit code: 0 success, 1 a failed operation (the
// message names the file and the problem), 2 a wrong option.
#pragma once

#include <CLI/CLI.hpp>

#include <memory>
#include <string>
#include <vector>

namespace ecoat::cli {

class Command {
public:
    virtual ~Command() = default;
    /// Adds the subcommand and its options to `app`; returns the subcommand.
    virtual CLI::App* add_to(CLI::App& app) = 0;
    /// Runs the subcommand once the command line has been parsed.
    virtual int run() = 0;
};

using Commands = std::vector<std::unique_ptr<Command>>;

/// Logs `message` as an error and returns `code` (1 or 2).
int fail(const std::string& message, int code = 1);

/// Logs a failed result's message; 2 when the caller's input was wrong, else 1.
template <class R>
requires requires(const R& r)
{
    r.invalid_argument();
}
int fail(const R& failed)
{
    return fail(failed.error(), failed.invalid_argument() ? 2 : 1);
}

/// The subcommands of each file, in the order `ecoat --help` lists them.
void add_dataset_commands(Commands& out);   // plan, synth, lookup, pack, fit-specular, thumbnail
void add_analysis_commands(Commands& out);  // lifetime, report
void add_import_commands(Commands& out);    // import images|utia|merl, simulate-capture
void add_world_commands(Commands& out);     // world

}  // namespace ecoat::cli
