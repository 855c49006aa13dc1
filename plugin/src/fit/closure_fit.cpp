#include "ecoat/closure_fit.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "core/shading.h"
#include "ecoat/log.h"

namespace ecoat {

using shading::cycles_ggx_reflection;
using shading::fresnel_dielectric;

namespace {

struct FitPoint {
    Vec3 wi, wv;
    double weight;  // cos_i cos_o (how much the pair lights a pixel), then the fit's own weights
};

double sq(double x)
{
    return x * x;
}

}  // namespace

std::vector<DirectionPair> fit_directions()
{
    std::vector<DirectionPair> out;
    for (int ih = 0; ih < 24; ++ih)
        for (int id = 0; id < 18; ++id)
            for (double phi_d : {0.0, 30.0, 60.0, 90.0})
                for (double phi_h : {0.0, 60.0, 120.0}) {
                    const double th = 90.0 * (ih / 24.0) * (ih / 24.0);
                    DirectionPair p = directions_from_half_diff(HalfDiffDeg{th, phi_h, 5.0 * id, phi_d});
                    if (p.wi.z >= 0.05 && p.wv.z >= 0.05) out.push_back(p);
                }
    return out;
}

std::vector<DirectionPair> fit_directions(const SamplingPlan& plan)
{
    std::vector<DirectionPair> out;
    for (const Sample& s : plan.samples) {
        if (s.theta_i > 87.0 || s.theta_v > 87.0) continue;
        out.push_back({direction_deg(s.theta_i, s.phi_i), direction_deg(s.theta_v, s.phi_v)});
    }
    return out;
}

Rgb closure_fit_brdf(const ClosureFit& f, Vec3 wi, Vec3 wv)
{
    if (wi.z <= 0.0 || wv.z <= 0.0) return {};
    const double glossy = cycles_ggx_reflection(f.glossy_roughness * f.glossy_roughness, wi, wv);
    double coat = 0.0;
    if (f.coat_weight > 0.0) {
        const Vec3 h = normalize(wi + wv);
        coat = f.coat_weight * fresnel_dielectric(dot(wi, h), f.coat_ior) *
               cycles_ggx_reflection(f.coat_roughness * f.coat_roughness, wi, wv);
    }
    auto c = [&](float kd, float ks) { return float(kd / kPi + ks * glossy + coat); };
    return {c(f.diffuse.r, f.glossy.r), c(f.diffuse.g, f.glossy.g), c(f.diffuse.b, f.glossy.b)};
}

std::string closure_fit_summary(const ClosureFit& f)
{
    char line[400];
    std::snprintf(
        line, sizeof line,
        "closures fitted: diffuse (%.3f, %.3f, %.3f), glossy (%.3f, %.3f, %.3f) roughness %.3f, "
        "coat %.3f (IOR %.2f, roughness %.3f); the emission carries the rest, %.1f%% RMS of the data",
        double(f.diffuse.r), double(f.diffuse.g), double(f.diffuse.b), double(f.glossy.r), double(f.glossy.g),
        double(f.glossy.b), f.glossy_roughness, f.coat_weight, f.coat_ior, f.coat_roughness,
        100.0 * f.residual);
    return line;
}

Result<Dataset> mean_tile_dataset(const Dataset& layout, const std::vector<Rgb>& means)
{
    using R = Result<Dataset>;
    DatasetHeader header = layout.header;
    header.tile_width = header.tile_height = 1;
    auto d = make_empty_dataset(header);
    if (!d) return R::failure(d.error());
    if (means.size() != size_t(d->slot_count())) return R::failure("one mean per slot is needed");
    for (int s = 0; s < d->slot_count(); ++s) {
        float* t = d->texel(s, 0, 0);
        t[0] = means[size_t(s)].r;
        t[1] = means[size_t(s)].g;
        t[2] = means[size_t(s)].b;
    }
    return d;
}

namespace {

// Weighted least squares of the data by kd / pi + ks glossy + w coat, kd and
// ks per channel, w shared (the coat is colourless), all non-negative.
struct Basis {
    std::vector<double> glossy, coat;
};

struct Solution {
    std::array<double, 3> kd{}, ks{};
    double w = 0.0;
    double error = 0.0;
};

class Problem {
public:
    Problem(std::vector<FitPoint> points, std::vector<Rgb> data)
        : points_(std::move(points)), data_(std::move(data))
    {
        for (size_t s = 0; s < points_.size(); ++s)
            for (int c = 0; c < 3; ++c) data_norm_ += points_[s].weight * sq(value(s, c));
    }
    double data_norm() const { return data_norm_; }

    std::vector<double> glossy_basis(double roughness) const
    {
        std::vector<double> b(points_.size());
        for (size_t s = 0; s < b.size(); ++s)
            b[s] = cycles_ggx_reflection(roughness * roughness, points_[s].wi, points_[s].wv);
        return b;
    }
    std::vector<double> coat_basis(double roughness, double ior) const
    {
        std::vector<double> b(points_.size());
        for (size_t s = 0; s < b.size(); ++s) {
            const Vec3 h = normalize(points_[s].wi + points_[s].wv);
            b[s] = fresnel_dielectric(dot(points_[s].wi, h), ior) *
                   cycles_ggx_reflection(roughness * roughness, points_[s].wi, points_[s].wv);
        }
        return b;
    }

    // The best non-negative (kd, ks, w) for the two lobes' basis values.
    Solution solve(const std::vector<double>& g, const std::vector<double>* coat) const
    {
        // Gram matrix of (diffuse, glossy, coat) and the data's projections.
        double A[3][3] = {}, B[3][3] = {};  // B[basis][channel]
        const double d0 = 1.0 / kPi;
        for (size_t s = 0; s < points_.size(); ++s) {
            const double w = points_[s].weight;
            const double b[3] = {d0, g[s], coat ? (*coat)[s] : 0.0};
            for (int i = 0; i < 3; ++i) {
                for (int j = 0; j < 3; ++j) A[i][j] += w * b[i] * b[j];
                for (int c = 0; c < 3; ++c) B[i][c] += w * b[i] * value(s, c);
            }
        }
        // Per channel, (kd, ks) for a given w, clamped at zero one at a time.
        auto channel = [&](int c, double w, double& kd, double& ks) {
            const double r0 = B[0][c] - w * A[0][2], r1 = B[1][c] - w * A[1][2];
            const double det = A[0][0] * A[1][1] - A[0][1] * A[0][1];
            kd = det > 1e-30 ? (A[1][1] * r0 - A[0][1] * r1) / det : 0.0;
            ks = det > 1e-30 ? (A[0][0] * r1 - A[0][1] * r0) / det : 0.0;
            if (kd < 0.0 || det <= 1e-30) {
                kd = 0.0;
                ks = A[1][1] > 0.0 ? std::max(0.0, r1 / A[1][1]) : 0.0;
            }
            if (ks < 0.0) {
                ks = 0.0;
                kd = std::max(0.0, r0 / A[0][0]);
            }
        };
        Solution best;
        best.error = -1.0;
        auto consider = [&](double w) {
            Solution s;
            s.w = std::max(0.0, w);
            for (int c = 0; c < 3; ++c) channel(c, s.w, s.kd[size_t(c)], s.ks[size_t(c)]);
            // E = |y|^2 - 2 x.B + x^T A x, per channel.
            double e = data_norm_;
            for (int c = 0; c < 3; ++c) {
                const double x[3] = {s.kd[size_t(c)], s.ks[size_t(c)], s.w};
                for (int i = 0; i < 3; ++i) {
                    e -= 2.0 * x[i] * B[i][c];
                    for (int j = 0; j < 3; ++j) e += x[i] * A[i][j] * x[j];
                }
            }
            s.error = std::max(0.0, e);
            if (best.error < 0.0 || s.error < best.error) best = s;
        };
        consider(0.0);
        if (coat && A[2][2] > 0.0) {
            // The w that is best with kd and ks unclamped, then a few steps of
            // a 1-D search about it (the clamps make E piecewise quadratic).
            const double det = A[0][0] * A[1][1] - A[0][1] * A[0][1];
            double num = 0.0, den = 3.0 * A[2][2];
            if (det > 1e-30) {
                const double a0 = A[0][2], a1 = A[1][2];
                const double q0 = (A[1][1] * a0 - A[0][1] * a1) / det,
                             q1 = (A[0][0] * a1 - A[0][1] * a0) / det;
                den -= 3.0 * (a0 * q0 + a1 * q1);
                for (int c = 0; c < 3; ++c) num += B[2][c] - (q0 * B[0][c] + q1 * B[1][c]);
            } else {
                for (int c = 0; c < 3; ++c) num += B[2][c];
            }
            const double w0 = den > 1e-30 ? num / den : 0.0;
            for (double f : {1.0, 0.5, 0.75, 1.25, 1.5}) consider(w0 * f);
            for (int c = 0; c < 3; ++c) consider(B[2][c] / A[2][2]);
        }
        return best;
    }

private:
    double value(size_t s, int c) const { return c == 0 ? data_[s].r : c == 1 ? data_[s].g : data_[s].b; }
    std::vector<FitPoint> points_;
    std::vector<Rgb> data_;
    double data_norm_ = 0.0;
};

// Golden-section search for the minimum of f over [lo, hi].
template <class F>
double golden_min(F f, double lo, double hi, int steps)
{
    const double g = 0.5 * (std::sqrt(5.0) - 1.0);
    double a = lo, b = hi, x1 = b - g * (b - a), x2 = a + g * (b - a);
    double f1 = f(x1), f2 = f(x2);
    for (int i = 0; i < steps; ++i) {
        if (f1 < f2) {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = f(x2);
        }
    }
    return f1 < f2 ? x1 : x2;
}

// The closures that fit `problem` best: a coarse grid over both roughnesses,
// then each refined in turn.
ClosureFit search_closures(const Problem& problem, double coat_ior)
{
    ClosureFit fit;
    fit.coat_ior = coat_ior;
    std::vector<double> glossy_grid, coat_grid = {0.02, 0.04, 0.07, 0.1, 0.15, 0.2, 0.3};
    for (int k = 0; k < 32; ++k) glossy_grid.push_back(0.03 + 0.97 * k / 31.0);
    std::vector<std::vector<double>> coat_bases;
    for (double r : coat_grid) coat_bases.push_back(problem.coat_basis(r, fit.coat_ior));
    double best_error = -1.0, best_g = 0.5, best_c = 0.05;
    bool best_has_coat = false;
    for (double rg : glossy_grid) {
        const std::vector<double> g = problem.glossy_basis(rg);
        for (size_t k = 0; k <= coat_grid.size(); ++k) {
            const bool has_coat = k < coat_grid.size();
            Solution s = problem.solve(g, has_coat ? &coat_bases[k] : nullptr);
            if (best_error < 0.0 || s.error < best_error) {
                best_error = s.error;
                best_g = rg;
                best_has_coat = has_coat && s.w > 0.0;
                best_c = has_coat ? coat_grid[k] : best_c;
            }
        }
    }
    std::vector<double> coat_b = problem.coat_basis(best_c, fit.coat_ior);
    auto error_at_glossy = [&](double rg) {
        return problem.solve(problem.glossy_basis(rg), best_has_coat ? &coat_b : nullptr).error;
    };
    const double step = 0.97 / 31.0;
    best_g = golden_min(error_at_glossy, std::max(0.01, best_g - step), std::min(1.0, best_g + step), 24);
    const std::vector<double> g = problem.glossy_basis(best_g);
    if (best_has_coat) {
        auto error_at_coat = [&](double rc) {
            const std::vector<double> c = problem.coat_basis(rc, fit.coat_ior);
            return problem.solve(g, &c).error;
        };
        best_c = golden_min(error_at_coat, std::max(0.005, best_c * 0.5), std::min(0.5, best_c * 1.6), 20);
        coat_b = problem.coat_basis(best_c, fit.coat_ior);
    }
    Solution s = problem.solve(g, best_has_coat ? &coat_b : nullptr);
    fit.diffuse = {float(s.kd[0]), float(s.kd[1]), float(s.kd[2])};
    fit.glossy = {float(s.ks[0]), float(s.ks[1]), float(s.ks[2])};
    fit.glossy_roughness = best_g;
    fit.coat_weight = best_has_coat ? s.w : 0.0;
    fit.coat_roughness = best_c;
    return fit;
}

}  // namespace

ClosureFit fit_closures(const Evaluator& evaluator, std::span<const DirectionPair> directions,
                        double coat_ior)
{
    std::vector<FitPoint> points;
    std::vector<LookupQuery> queries;
    for (const DirectionPair& p : directions) {
        if (p.wi.z <= 0.0 || p.wv.z <= 0.0) continue;
        points.push_back({p.wi, p.wv, p.wi.z * p.wv.z});
        queries.push_back({p.wi, p.wv, 0.5, 0.5});
    }
    std::vector<Rgb> data(points.size());
    evaluate_batch(evaluator, queries, data, 1);
    // A pair whose data is not finite says nothing (a file with NaN pixels is
    // refused when read; a model could still give one): left out.
    size_t kept = 0;
    for (size_t k = 0; k < points.size(); ++k)
        if (std::isfinite(data[k].r) && std::isfinite(data[k].g) && std::isfinite(data[k].b)) {
            points[kept] = points[k];
            data[kept] = data[k];
            ++kept;
        }
    points.resize(kept);
    data.resize(kept);
    // Relative errors: each pair's weight over (v + m / 4)^2, v the mean of
    // its data's channels and m the median of the v that are not black (so
    // that the pairs a coating leaves black, or nearly, do not decide the fit
    // alone). Weighted by the values themselves, the highlight, two
    // and three orders brighter than the rest, decided everything, and the
    // fit shone 5x brighter than the data off the highlight (the bench's
    // metallic); that is what Cycles' sampling of the world, bounce light,
    // other surfaces, EEVEE and the denoiser see of the coating.
    std::vector<double> level(points.size());
    for (size_t s = 0; s < points.size(); ++s) level[s] = (data[s].r + data[s].g + data[s].b) / 3.0;
    std::vector<double> sorted;
    for (double l : level)
        if (l > 0.0) sorted.push_back(l);
    std::nth_element(sorted.begin(), sorted.begin() + long(sorted.size() / 2), sorted.end());
    const double floor = sorted.empty() ? 0.0 : 0.25 * sorted[sorted.size() / 2];
    for (size_t s = 0; s < points.size(); ++s) {
        const double scale = std::max(level[s], 0.0) + floor;
        if (scale > 0.0) points[s].weight /= scale * scale;
    }

    ClosureFit fit;
    fit.coat_ior = coat_ior > 1.0 ? coat_ior : 1.5;
    const Problem first(points, data);
    if (first.data_norm() <= 0.0) {
        fit.residual = 0.0;
        return fit;
    }
    fit = search_closures(first, fit.coat_ior);
    // A fit above the data costs more than one below it: where the closures
    // give more than the data, the emission takes the difference away again,
    // and Cycles' noise in the closures' share (it picks one lamp a sample,
    // the emission subtracts every lamp) shows as specks below zero. So the
    // pairs the last fit overshoots weigh 16x more and the fit is made again,
    // three rounds (asymmetric least squares). On the bench's demo crop, 16x
    // left as much noise as the fit of absolute errors (RMSE 0.054 against
    // 0.055), weighting them 4x more (0.059); compounding 4x from round to
    // round instead left a coating that is black off a sharp highlight with
    // almost no highlight in its closures.
    const std::vector<FitPoint> relative = points;
    for (int round = 0; round < 3; ++round) {
        for (size_t k = 0; k < points.size(); ++k) {
            const Rgb f = closure_fit_brdf(fit, points[k].wi, points[k].wv);
            const bool over = f.r + f.g + f.b > data[k].r + data[k].g + data[k].b;
            points[k].weight = relative[k].weight * (over ? 16.0 : 1.0);
        }
        fit = search_closures(Problem(points, data), fit.coat_ior);
    }
    // What is left, as the cosine-weighted RMS of the data's.
    double left = 0.0, norm = 0.0;
    for (size_t k = 0; k < data.size(); ++k) {
        const FitPoint& pt = points[k];
        const double cosines = pt.wi.z * pt.wv.z;
        const Rgb f = closure_fit_brdf(fit, pt.wi, pt.wv), d = data[k];
        left += cosines * (sq(d.r - f.r) + sq(d.g - f.g) + sq(d.b - f.b));
        norm += cosines * (sq(d.r) + sq(d.g) + sq(d.b));
    }
    fit.residual = norm > 0.0 ? std::sqrt(left / norm) : 0.0;
    return fit;
}

}  // namespace ecoat
