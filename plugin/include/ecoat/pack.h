// ecoat/pack.h — textures for the OSL shader (osl/ecoat_coating.osl).
//
// A pack is a folder with a fixed set of files (OptiX needs constant paths):
//   ecoat_atlas_N.exr  tiled, MIP-mapped half-float RGB pages of the tiles,
//                    N = 0 .. pages-1, all of one size (at most page_size^2
//                    px, at most kMaxAtlasPages); slot s lies on page
//                    s / slots_per_page at column (s % slots_per_page) %
//                    atlas_columns, row (s % slots_per_page) / atlas_columns,
//                    each tile inside a gutter of its own wrapped edges:
//                    half a tile (atlas_mip = 1: tiles of a power of two, so
//                    that every MIP level down to the tile's one texel keeps
//                    the tiles apart), else ECOAT_ATLAS_GUTTER texels
//   ecoat_cells.exr  tiled float: per grid cell, R = its slot (-1: not
//                    captured), G = the slot of the nearest captured cell;
//                    x = theta_h index, y = (theta_d, phi_d, phi_h) flattened.
//                    BTF: 81 x 81, x = camera direction, y = light direction,
//                    R = G = the slot shown there (the specular fix applied;
//                    the shader reads it only at each light's mirror
//                    direction, elsewhere the slot is light x 81 + camera)
//   ecoat_corners.exr tiled float RGBA, laid out as the cells: per cell c,
//                    the slots (-1: not captured, or beyond the grid) of c,
//                    of c's upper neighbour along the grid's first varying
//                    axis (theta_h), along its second, and along both, so
//                    that one read gives four corners of the interpolation.
//                    BTF: one texel of -1
//   ecoat_pattern.exr tiled half RGB, one tile's size: each texel over its
//                    slot's mean, averaged over the slots (mean 1): the
//                    texel pattern the fitted Diffuse follows
//                    (MIP-mapped)
//   ecoat_means.exr  float RGB: each slot's mean, slot s at texel
//                    (s % means_width, s / means_width), what a tile seen
//                    from afar blends into
//   ecoat_pack.json  what the shader and the add-on need to address them,
//                    written last, so its presence marks a complete pack.
#pragma once

#include <string>

#include "ecoat/contract.h"
#include "ecoat/dataset.h"
#include "ecoat/lookup.h"
#include "ecoat/result.h"

namespace ecoat {

/// The pack's file names (above), written here only.
inline constexpr const char* kPackManifestFile = "ecoat_pack.json";
inline constexpr const char* kCellsFile = "ecoat_cells.exr";
inline constexpr const char* kCornersFile = "ecoat_corners.exr";
inline constexpr const char* kPatternFile = "ecoat_pattern.exr";
inline constexpr const char* kMeansFile = "ecoat_means.exr";
inline constexpr const char* kFlakeNormalFile = "ecoat_flake_normal.exr";
inline constexpr const char* kFlakeColorFile = "ecoat_flake_color.exr";
inline constexpr const char* kFlakeRoughnessFile = "ecoat_flake_roughness.exr";
inline constexpr const char* kViewColorFile = "ecoat_view_color.exr";
/// Atlas page N is kAtlasPrefix + N + kAtlasSuffix.
inline constexpr const char* kAtlasPrefix = "ecoat_atlas_";
inline constexpr const char* kAtlasSuffix = ".exr";

struct PackOptions {
    /// Edge of a texture page, px: 4096 keeps a page at 100 MB of half-float
    /// RGB and within every GPU's texture limits.
    int page_size = kDefaultPageSize;
};

/// Writes the pack for `dataset` into `out_dir` (created if needed). Each file
/// is written under a temporary name and renamed into place.
/// `source_path` is recorded in the manifest (may be empty).
/// `options` decide the BTF specular fix; the manifest records the lobe.
Status pack_dataset(const Dataset& dataset, const std::string& out_dir, const std::string& source_path,
                    const LookupOptions& options = {}, const PackOptions& pack = {});

/// The same from a dataset file, read one page of tiles at a time: memory
/// stays proportional to one output page, not to the dataset.
Status pack_dataset_file(const std::string& path, const std::string& out_dir,
                         const LookupOptions& options = {}, const PackOptions& pack = {});

}  // namespace ecoat
