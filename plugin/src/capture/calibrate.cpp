// calibrate.cpp — tiles to BRDF (see calibrate.h).
#include "capture/calibrate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "ecoat/angles.h"
#include "ecoat/log.h"

namespace ecoat::capture {

namespace {

double mean_luminance(const std::vector<float>& t)
{
    double s = 0;
    for (size_t k = 0; k + 2 < t.size(); k += 3) s += 0.2126 * t[k] + 0.7152 * t[k + 1] + 0.0722 * t[k + 2];
    return s / double(std::max<size_t>(1, t.size() / 3));
}

// The plan's "diffuse part": the samples whose half vector lies at least
// this far from the normal, where a coating's specular lobes (the clear coat,
// a metal's highlight, the flakes' glints, which sit within about 25 degrees
// of the mirror direction) have faded and what remains is a diffuse base, no
// brighter than a white reference. Near the highlight any glossy coating is
// brighter than white, and says nothing about the white.
constexpr double kDiffuseHalfAngleDeg = 30.0;
// A white "far darker than the sample": the sample's BRDF over twice a
// perfect white's (2 / pi) at every diffuse sample (a wrong exposure of the
// white, the tables swapped).
constexpr double kFarDarker = 2.0;

// "table 'white.csv' row 3 (photo '...')": the white's row in messages.
std::string white_photo(const Table& white, int row)
{
    const Row& r = white.rows[size_t(row)];
    return white.where(r) + " (photo '" + r.file + "')";
}

// What a white reference can tell about itself: that it is far darker than
// the sample everywhere on the diffuse part of the plan. (A white texel at or
// below the camera's black is refused where the ratio is taken.)
Status check_white_reference(const SamplingPlan& plan, const std::vector<int>& samples,
                             const std::vector<std::vector<float>>& tiles, const Table& white,
                             const std::vector<int>& white_rows,
                             const std::vector<std::vector<float>>& white_tiles, double albedo)
{
    double lowest = 1e300;
    size_t lowest_k = 0, diffuse = 0;
    for (size_t k = 0; k < samples.size(); ++k) {
        const Sample& p = plan.samples[size_t(samples[k])];
        const Vec3 h = normalize(direction_deg(p.theta_i, p.phi_i) + direction_deg(p.theta_v, p.phi_v));
        if (std::acos(clamp_unit(h.z)) * kRadToDeg < kDiffuseHalfAngleDeg) continue;
        const double white_mean = mean_luminance(white_tiles[k]);
        const double ratio = white_mean > 0.0 ? mean_luminance(tiles[k]) / white_mean : 1e300;
        ++diffuse;
        if (ratio < lowest) lowest = ratio, lowest_k = k;
    }
    if (diffuse == 0 || lowest * albedo <= kFarDarker) return {};
    char ratio_text[32];
    std::snprintf(ratio_text, sizeof ratio_text, "%.3g", lowest);
    return Status::failure(
        "white reference " + white_photo(white, white_rows[lowest_k]) +
        ": far darker than the sample at every one of " + std::to_string(diffuse) +
        " diffuse geometries (half angle >= " + std::to_string(int(kDiffuseHalfAngleDeg)) +
        " deg; sample / white >= " + ratio_text +
        ", where no coating beats a white): its exposure is wrong, or the tables are swapped");
}

}  // namespace

Status calibrate_with_white(Dataset& dataset, const SamplingPlan& plan, const std::vector<int>& samples,
                            const std::vector<std::vector<float>>& tiles, const Table& white,
                            const std::vector<int>& white_rows,
                            const std::vector<std::vector<float>>& white_tiles, double albedo)
{
    if (Status st = check_white_reference(plan, samples, tiles, white, white_rows, white_tiles, albedo); !st)
        return st;
    const size_t texels = size_t(dataset.header.tile_width) * size_t(dataset.header.tile_height) * 3;
    const float scale = float(albedo / kPi);
    for (size_t k = 0; k < samples.size(); ++k) {
        const std::vector<float>& wt = white_tiles[k];
        float* dst = dataset.texel(samples[k], 0, 0);
        for (size_t i = 0; i < texels; ++i) {
            if (!(wt[i] > 0.f))
                return Status::failure("white reference " + white_photo(white, white_rows[k]) +
                                       ": black at texel " + std::to_string(i / 3) + " of the tile");
            dst[i] = tiles[k][i] / wt[i] * scale;
        }
    }
    return {};
}

void calibrate_with_factor(Dataset& dataset, const std::vector<int>& samples,
                           const std::vector<std::vector<float>>& tiles, double calibration)
{
    const size_t texels = size_t(dataset.header.tile_width) * size_t(dataset.header.tile_height) * 3;
    const float scale = float(calibration > 0.0 ? calibration : 1.0);
    if (!(calibration > 0.0))
        log_info("no white reference or calibration factor: the photos are taken as BRDF x exposure");
    for (size_t k = 0; k < samples.size(); ++k) {
        float* dst = dataset.texel(samples[k], 0, 0);
        for (size_t i = 0; i < texels; ++i) dst[i] = tiles[k][i] * scale;
    }
}

}  // namespace ecoat::capture
