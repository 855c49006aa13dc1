#include "ecoat/analysis.h"

#include <algorithm>
#include <cmath>
#include <limits>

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

}  // namespace

PeakShape measure_peak(const std::vector<double>& x, const std::vector<double>& curve)
{
    PeakShape out;
    const size_t steps = std::min(x.size(), curve.size());
    if (steps == 0) return out;
    const double step = steps > 1 ? (x[steps - 1] - x[0]) / double(steps - 1) : 1.0;
    size_t best_s = size_t(std::max_element(curve.begin(), curve.begin() + long(steps)) - curve.begin());
    double best = curve[best_s], half = 0.5 * best;
    out.at_deg = x[best_s];
    size_t lo = best_s, hi = best_s;
    while (lo > 0 && curve[lo - 1] >= half) --lo;
    while (hi + 1 < steps && curve[hi + 1] >= half) ++hi;
    double left = x[lo], right = x[hi];
    if (lo > 0) left -= step * (curve[lo] - half) / std::max(curve[lo] - curve[lo - 1], 1e-300);
    if (hi + 1 < steps) right += step * (curve[hi] - half) / std::max(curve[hi] - curve[hi + 1], 1e-300);
    out.width_deg = right - left;
    if (!(best > 0.0)) return out;
    const double centre = 0.5 * (left + right), sigma = std::max(out.width_deg, step) / 2.3548;
    double sq = 0.0;
    int n = 0;
    for (size_t s = 0; s < steps; ++s) {
        double d = x[s] - centre;
        if (std::fabs(d) > 1.5 * out.width_deg) continue;
        double e = curve[s] - best * std::exp(-0.5 * d * d / (sigma * sigma));
        sq += e * e;
        ++n;
    }
    out.irregularity = n > 0 ? std::sqrt(sq / n) / best : 0.0;
    return out;
}

LifetimeSweep lifetime_sweep(const Evaluator& coating, double pixel, int patch_px, double step_deg, int top)
{
    LifetimeSweep out;
    const Vec3 wv = direction_deg(45.0, 180.0);
    for (double a = -80.0; a <= 80.0 + 1e-9; a += step_deg) out.light_deg.push_back(a);
    const size_t steps = out.light_deg.size(), pixels = size_t(patch_px) * patch_px;
    std::vector<double> value(steps * pixels);
    std::vector<LookupQuery> queries(pixels);
    std::vector<Rgb> results(pixels);
    for (size_t s = 0; s < steps; ++s) {
        double a = out.light_deg[s] * kDegToRad;
        Vec3 wi{std::sin(a), 0.0, std::cos(a)};
        for (int y = 0; y < patch_px; ++y)  // pixel centres, in tile units
            for (int x = 0; x < patch_px; ++x)
                queries[size_t(y) * patch_px + x] = {wi, wv, (x + 0.5) * pixel, (y + 0.5) * pixel};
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
    std::vector<double> lifetimes, irregularities;
    for (int k = 0; k < std::min<int>(top, int(pixels)); ++k) {
        std::vector<double> curve(steps);
        for (size_t s = 0; s < steps; ++s) curve[s] = value[s * pixels + peaks[k].second];
        PeakShape shape = measure_peak(out.light_deg, curve);
        lifetimes.push_back(shape.width_deg);
        irregularities.push_back(shape.irregularity);
        if (k == 0) {
            out.curve = curve;
            out.peak = shape;
        }
    }
    out.median_lifetime_deg = median(lifetimes);
    out.median_irregularity = median(irregularities);
    return out;
}

}  // namespace ecoat
