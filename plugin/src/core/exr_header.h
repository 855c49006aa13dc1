// exr_header.h — the OpenEXR header walk that runs before OpenImageIO opens
// a file (dataset.cpp): OpenEXR allocates attributes at sizes a file declares,
// and OpenImageIO aborts the process on a channel type OpenEXR does not
// define, so no image of ours reaches either unchecked.
#pragma once

#include <string>

namespace ecoat {

/// Empty when `path` is not an OpenEXR file (by its magic number: other
/// formats are for their own readers) or its header walks clean; otherwise
/// what is wrong with it.
std::string exr_file_problem(const std::string& path);

}  // namespace ecoat
