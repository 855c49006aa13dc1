// outputs.h — what every command checks before it writes: an output is never
// one of its inputs, and never replaces a file ecoat did not write unless the
// user says --overwrite (docs/robustness.md).
#pragma once

#include <string>
#include <vector>

namespace ecoat::cli {

/// The kinds of file a command writes, each recognised by its own marker.
enum class OutputKind {
    dataset,      ///< an EXR with ecoat:format_version
    thumbnail,    ///< a PNG with ecoat:thumbnail
    world_table,  ///< an EXR with ecoat:world_table
    world_map,    ///< an EXR with ecoat:world_map
};

/// 0 where `out` may be written: it is none of `inputs` (compared by device
/// and inode, so another name or a link to an input is caught; empty inputs
/// and synth:NAME are skipped), not a folder, and absent or a file of `kind`
/// (or `overwrite`). Else logs why, naming the file, and returns the exit
/// code (2: the options name the same file twice; 1 otherwise).
int check_output_file(const std::string& option, const std::string& out,
                      const std::vector<std::string>& inputs, OutputKind kind, bool overwrite);

/// 0 where the folder `out` contains none of `inputs`; else the exit code.
int check_output_folder(const std::string& option, const std::string& out,
                        const std::vector<std::string>& inputs);

}  // namespace ecoat::cli
