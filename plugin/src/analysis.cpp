#include "ecoat/analysis.h"

#include <algorithm>
#include <cmath>

namespace ecoat {

namespace {

double luminance(Rgb c)
{
    return 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b;
}

double median(std::vector<double> v)
{
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

struct PeakShape {
    double at = 0.0, width = 0.0, roughness = 0.0;
};

// Where a curve peaks, its width at half height (interpolated at both
// crossings) and its total variation within +-3 widths over 2 x peak.
PeakShape peak_shape(const std::vector<double>& x, const std::vector<double>& curve, double step)
{
    PeakShape out;
    size_t steps = curve.size(),
           best_s = size_t(std::max_element(curve.begin(), curve.end()) - curve.begin());
    double best = curve[best_s], half = 0.5 * best;
    out.at = x[best_s];
    size_t lo = best_s, hi = best_s;
    while (lo > 0 && curve[lo - 1] >= half) --lo;
    while (hi + 1 < steps && curve[hi + 1] >= half) ++hi;
    double left = x[lo], right = x[hi];
    if (lo > 0) left -= step * (curve[lo] - half) / std::max(curve[lo] - curve[lo - 1], 1e-300);
    if (hi + 1 < steps) right += step * (curve[hi] - half) / std::max(curve[hi] - curve[hi + 1], 1e-300);
    out.width = right - left;
    double tv = 0.0;
    for (size_t s = 1; s < steps; ++s)
        if (std::fabs(x[s] - out.at) <= 3.0 * out.width) tv += std::fabs(curve[s] - curve[s - 1]);
    out.roughness = best > 0 ? tv / (2.0 * best) : 0.0;
    return out;
}

}  // namespace

LifetimeSweep lifetime_sweep(const Evaluator& coating, double pixel_mm, int patch_px, double step_deg,
                             int top)
{
    LifetimeSweep out;
    const Vec3 wv = direction_deg(45.0, 180.0);
    for (double a = -80.0; a <= 80.0 + 1e-9; a += step_deg) out.light_deg.push_back(a);
    const size_t steps = out.light_deg.size(), pixels = size_t(patch_px) * patch_px;
    // Tile position of the pixel centres; the tile is 1 x 1 in these units,
    // so a pixel of pitch pixel_mm spans pixel_mm / tile_mm.
    std::vector<double> value(steps * pixels);
    std::vector<LookupQuery> queries(pixels);
    std::vector<Rgb> results(pixels);
    for (size_t s = 0; s < steps; ++s) {
        double a = out.light_deg[s] * kDegToRad;
        Vec3 wi{std::sin(a), 0.0, std::cos(a)};
        for (int y = 0; y < patch_px; ++y)
            for (int x = 0; x < patch_px; ++x)
                queries[size_t(y) * patch_px + x] = {wi, wv, (x + 0.5) * pixel_mm, (y + 0.5) * pixel_mm};
        evaluate_batch(coating, queries, results);
        for (size_t p = 0; p < pixels; ++p) value[s * pixels + p] = luminance(results[p]);
    }
    // Excess over the patch mean at each step.
    for (size_t s = 0; s < steps; ++s) {
        double mean = 0.0;
        for (size_t p = 0; p < pixels; ++p) mean += value[s * pixels + p];
        mean /= double(pixels);
        for (size_t p = 0; p < pixels; ++p) value[s * pixels + p] -= mean;
    }
    // Each pixel's peak; the highest first.
    std::vector<std::pair<double, size_t>> peaks(pixels);
    for (size_t p = 0; p < pixels; ++p) {
        double m = -1e300;
        for (size_t s = 0; s < steps; ++s) m = std::max(m, value[s * pixels + p]);
        peaks[p] = {m, p};
    }
    std::sort(peaks.begin(), peaks.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    std::vector<double> lifetimes, roughnesses;
    for (int k = 0; k < std::min<int>(top, int(pixels)); ++k) {
        std::vector<double> curve(steps);
        for (size_t s = 0; s < steps; ++s) curve[s] = value[s * pixels + peaks[k].second];
        PeakShape shape = peak_shape(out.light_deg, curve, step_deg);
        lifetimes.push_back(shape.width);
        roughnesses.push_back(shape.roughness);
        if (k == 0) {
            out.curve = curve;
            out.peak_deg = shape.at;
            out.lifetime_deg = shape.width;
            out.roughness = shape.roughness;
        }
    }
    out.median_lifetime_deg = median(lifetimes);
    out.median_roughness = median(roughnesses);
    return out;
}

}  // namespace ecoat
