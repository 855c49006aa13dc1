// Textures for the shader, written the one way every ecoat texture is
// (texture_file.cpp): tiled OpenEXR through maketx, under a temporary name, read back,
// then renamed into place; refused where the disk cannot hold it. Internal.
#pragma once

#include <OpenImageIO/imagebuf.h>

#include <filesystem>

#include "ecoat/result.h"

namespace ecoat {

Status make_tx(const OIIO::ImageBuf& image, const std::filesystem::path& target, bool mipmap);

}  // namespace ecoat
