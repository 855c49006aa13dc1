// Textures for the shader, written the one way every ecoat texture is
// (texture_file.cpp): tiled OpenEXR as maketx writes it (64 x 64 tiles, the
// same metadata), under a temporary name, then renamed into place; refused
// where the disk cannot hold it. Internal.
#pragma once

#include <OpenImageIO/imagebuf.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "ecoat/result.h"

namespace ecoat {

/// `image` through OpenImageIO's maketx (box-filtered MIP levels if `mipmap`).
Status make_tx(const OIIO::ImageBuf& image, const std::filesystem::path& target, bool mipmap);

/// One level of a texture: half-float RGB, [y][x][rgb], as OpenImageIO's
/// convert_pixel_values stores a half.
struct HalfImage {
    int width = 0, height = 0;
    std::vector<std::uint16_t> texels;
};

/// A texture whose levels the caller made: level 0 alone, or every MIP level
/// down to 1 x 1, each the one before halved and rounded down (OpenEXR's
/// ROUND_DOWN, as maketx makes them). `average` is the mean of level 0
/// (maketx's oiio:AverageColor).
Status write_texture_levels(const std::vector<HalfImage>& levels, const float average[3],
                            const std::filesystem::path& target);

}  // namespace ecoat
