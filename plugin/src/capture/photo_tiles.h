// photo_tiles.h — internal to the capture importer: each matched photograph
// to its tile. The tile's corners (the whole photo, --crop, the table's
// corners or the fiducial markers), rectified to the tile size, divided by
// the photo's exposure.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "capture/capture_io.h"
#include "capture/import_table.h"
#include "ecoat/capture.h"
#include "ecoat/result.h"

namespace ecoat::capture {

/// The tiles of `table`'s rows `rows` (tile_size² RGB floats each, linear
/// Rec.709 over the exposure), read in parallel with progress under `what`;
/// the first failure in row order wins, naming the table, row and photo.
/// `given`: per row, corners to use instead of the photo's own (or empty);
/// `used` receives the corners of every row.
Status tiles_of(const Table& table, const std::vector<int>& rows, const ImportImagesOptions& options,
                const ColorConverter& color, std::vector<std::vector<float>>& out, const std::string& what,
                const std::vector<std::array<Point2, 4>>& given, std::vector<std::array<Point2, 4>>& used);

}  // namespace ecoat::capture
