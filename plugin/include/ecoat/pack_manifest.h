// ecoat/pack_manifest.h — a pack's manifest (ecoat_pack.json) read as data.
//
// A pack may come from elsewhere (a cache someone edited): its manifest is
// never taken as instructions. Every value the shader and the add-on take is
// checked by type and range, and every file it names must be a plain file
// name in the pack's folder (no folder part, no "..", not hidden, not
// absolute). The add-on's reader (addon/ecoat/manifest_check.py) applies the
// same rules; tests/fuzz/pack_manifest_fuzz.cpp fuzzes this one.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "ecoat/result.h"

namespace ecoat {

struct PackManifest {
    std::string representation;
    int slot_count = 0;
    std::vector<std::string> atlas_pages;
    std::string cells;
    /// Every file the manifest records (name, bytes, SHA-1): what ecoat wrote.
    std::vector<std::string> files;
};

/// The manifest in `text`, or why it cannot be trusted. Never throws.
Result<PackManifest> parse_pack_manifest(std::string_view text);

/// The manifest of the pack in `folder`: a regular file (not a link, not a
/// FIFO) of at most a few MB, parsed as above.
Result<PackManifest> read_pack_manifest(const std::filesystem::path& folder);

}  // namespace ecoat
