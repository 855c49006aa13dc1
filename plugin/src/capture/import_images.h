// import_images.h — internal to the capture importer: a checked table of
// photographs to a dataset, the step `import images` and `import utia` share.
#pragma once

#include "capture/capture_io.h"
#include "capture/import_table.h"
#include "ecoat/capture.h"
#include "ecoat/dataset.h"
#include "ecoat/result.h"

namespace ecoat::capture {

/// Matches the table to a plan (plan_match.h), turns each matched photo into
/// its tile (photo_tiles.h) and each tile into BRDF (calibrate.h); missing
/// samples, where allowed, are filled from the nearest photographed one, and
/// a BTF gets its specular lobe fitted. `options.table` is not read: `table`
/// is the table.
Result<Dataset> import_photos(const Table& table, const ImportImagesOptions& options,
                              const ColorConverter& color);

}  // namespace ecoat::capture
