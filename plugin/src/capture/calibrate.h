// calibrate.h — internal to the capture importer: tiles of radiance × exposure
// to BRDF in 1/sr, by a white reference or a calibration factor
// (docs/captures.md, "The white reference").
#pragma once

#include <vector>

#include "capture/import_table.h"
#include "ecoat/dataset.h"
#include "ecoat/plan.h"
#include "ecoat/result.h"

namespace ecoat::capture {

/// Writes each matched sample's BRDF into `dataset`: its tile over the white
/// reference's tile at the same geometry, texel by texel, times albedo / pi
/// (a white Lambertian of albedo A has BRDF A / pi; the light's falloff and
/// colour and the lens cancel in the ratio). `samples[k]` is the plan index
/// of matched sample k, `tiles[k]` its tile, `white_rows[k]` the row of
/// `white` photographed at its geometry and `white_tiles[k]` that row's tile.
/// Refuses, naming the white's row and photo, a white far darker than the
/// sample on every diffuse sample of the plan (its exposure wrong, or the
/// tables swapped) and a white texel at or below zero.
Status calibrate_with_white(Dataset& dataset, const SamplingPlan& plan, const std::vector<int>& samples,
                            const std::vector<std::vector<float>>& tiles, const Table& white,
                            const std::vector<int>& white_rows,
                            const std::vector<std::vector<float>>& white_tiles, double albedo);

/// Writes each matched sample's BRDF into `dataset` as its tile times
/// `calibration`; without a positive one the tile is taken as the BRDF (said
/// at info level).
void calibrate_with_factor(Dataset& dataset, const std::vector<int>& samples,
                           const std::vector<std::vector<float>>& tiles, double calibration);

}  // namespace ecoat::capture
