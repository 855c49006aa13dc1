#include "ecoat/lookup.h"

#include <algorithm>
#include <cmath>
#include <thread>
#include <vector>

namespace ecoat {

namespace {

// One axis of the lookup: the lower neighbour, its weight partner and the
// fraction towards the upper one.
struct AxisPosition {
    int lo = 0, hi = 0;
    double frac = 0.0;
    int nearest = 0;
};

AxisPosition locate(const Axis& axis, double angle_deg)
{
    AxisPosition p;
    if (axis.kind == AxisKind::fixed || axis.count == 1) return p;
    double t = axis.continuous_index(angle_deg);
    if (axis.kind == AxisKind::periodic) {
        t = std::fmod(t, double(axis.count));
        if (t < 0.0) t += axis.count;
        p.lo = static_cast<int>(std::floor(t)) % axis.count;
        p.hi = (p.lo + 1) % axis.count;
        p.frac = t - std::floor(t);
        p.nearest = static_cast<int>(std::floor(t + 0.5)) % axis.count;
        return p;
    }
    t = std::clamp(t, 0.0, double(axis.count - 1));
    p.lo = std::min(static_cast<int>(std::floor(t)), axis.count - 2);
    p.hi = p.lo + 1;
    p.frac = t - p.lo;
    p.nearest = static_cast<int>(std::floor(t + 0.5));
    return p;
}

}  // namespace

DatasetEvaluator::DatasetEvaluator(std::shared_ptr<const Dataset> dataset) : dataset_(std::move(dataset)) {}

Rgb DatasetEvaluator::spatial(int slot, double u, double v) const
{
    const int w = dataset_->header.tile_width, h = dataset_->header.tile_height;
    double x = u * w - 0.5, y = v * h - 0.5;
    double fx = std::floor(x), fy = std::floor(y);
    double ax = x - fx, ay = y - fy;
    auto wrap = [](long i, int n) { return static_cast<int>(((i % n) + n) % n); };
    int x0 = wrap(long(fx), w), x1 = wrap(long(fx) + 1, w);
    int y0 = wrap(long(fy), h), y1 = wrap(long(fy) + 1, h);
    const float* a = dataset_->texel(slot, x0, y0);
    const float* b = dataset_->texel(slot, x1, y0);
    const float* c = dataset_->texel(slot, x0, y1);
    const float* d = dataset_->texel(slot, x1, y1);
    float out[3];
    for (int k = 0; k < 3; ++k)
        out[k] = float((1 - ay) * ((1 - ax) * a[k] + ax * b[k]) + ay * ((1 - ax) * c[k] + ax * d[k]));
    return {out[0], out[1], out[2]};
}

Rgb DatasetEvaluator::evaluate_half_diff(const HalfDiffDeg& a, double u, double v) const
{
    const SamplingPlan& plan = dataset_->plan;
    const AngularGrid& g = plan.grid;
    AxisPosition pos[4] = {locate(g.theta_h, a.theta_h), locate(g.theta_d, a.theta_d),
                           locate(g.phi_d, fold_phi_d_deg(a.phi_d)), locate(g.phi_h, a.phi_h)};
    const Axis* axes[4] = {&g.theta_h, &g.theta_d, &g.phi_d, &g.phi_h};

    // Weights of the 2^k corners, over captured cells only, renormalised.
    double acc[3] = {0, 0, 0}, wsum = 0.0;
    for (int corner = 0; corner < 16; ++corner) {
        double w = 1.0;
        int idx[4];
        bool skip = false;
        for (int k = 0; k < 4; ++k) {
            bool upper = (corner >> k) & 1;
            if (axes[k]->count == 1) {
                if (upper) skip = true;
                idx[k] = 0;
                continue;
            }
            idx[k] = upper ? pos[k].hi : pos[k].lo;
            w *= upper ? pos[k].frac : 1.0 - pos[k].frac;
        }
        if (skip || w <= 0.0) continue;
        int slot = plan.cell_slot[g.cell_index(idx[0], idx[1], idx[2], idx[3])];
        if (slot < 0) continue;
        Rgb c = spatial(slot, u, v);
        acc[0] += w * c.r;
        acc[1] += w * c.g;
        acc[2] += w * c.b;
        wsum += w;
    }
    if (wsum <= 0.0) {
        int cell = g.cell_index(pos[0].nearest, pos[1].nearest, pos[2].nearest, pos[3].nearest);
        return spatial(plan.nearest_slot[cell], u, v);
    }
    return {float(acc[0] / wsum), float(acc[1] / wsum), float(acc[2] / wsum)};
}

Rgb DatasetEvaluator::evaluate(const LookupQuery& q) const
{
    if (q.wi.z <= 0.0 || q.wv.z <= 0.0) return {};
    HalfDiffDeg a = half_diff_from_directions(q.wi, q.wv);
    // With H on the normal only phi_h + phi_d is defined. Where the grid fixes
    // phi_d and varies phi_h (the anisotropic representations), keep the fixed
    // phi_d and give the rotation of the pair about N to phi_h, as the plan's
    // own samples at theta_h = 0 do.
    const AngularGrid& g = dataset_->plan.grid;
    Vec3 h = normalize(normalize(q.wi) + normalize(q.wv));
    if (std::hypot(h.x, h.y) < kPoleEpsilon && g.phi_d.kind == AxisKind::fixed &&
        g.phi_h.kind != AxisKind::fixed) {
        Vec3 wi = normalize(q.wi);
        a.phi_d = g.phi_d.fixed_value;
        // wi on the normal too (wi = wv = N): one configuration; phi_h = 0.
        a.phi_h = std::hypot(wi.x, wi.y) < kPoleEpsilon
                      ? 0.0
                      : wrap_degrees(spherical_angles_deg(wi).phi - g.phi_d.fixed_value);
    }
    return evaluate_half_diff(a, q.u, q.v);
}

Result<std::shared_ptr<const Evaluator>> open_evaluator(const std::string& spec, std::uint64_t seed)
{
    using R = Result<std::shared_ptr<const Evaluator>>;
    if (spec.rfind("synth:", 0) == 0) {
        auto model = make_coating_model(spec.substr(6), seed);
        if (!model) return R::failure(model.error());
        return R(std::make_shared<ModelEvaluator>(*model));
    }
    auto d = read_dataset(spec);
    if (!d) return R::failure(d.error());
    if (!is_half_difference(d->header.plan.representation))
        return R::failure("dataset '" + spec + "': lookups of representation '" +
                          std::string(representation_name(d->header.plan.representation)) +
                          "' are not supported by this build yet");
    return R(std::make_shared<DatasetEvaluator>(std::make_shared<const Dataset>(d.take())));
}

void evaluate_batch(const Evaluator& evaluator, std::span<const LookupQuery> queries, std::span<Rgb> results,
                    int threads)
{
    const size_t n = std::min(queries.size(), results.size());
    if (threads <= 0) threads = std::max(1u, std::thread::hardware_concurrency());
    threads = static_cast<int>(std::min<size_t>(threads, std::max<size_t>(1, n / 256)));
    auto run = [&](size_t begin, size_t end) {
        for (size_t k = begin; k < end; ++k) results[k] = evaluator.evaluate(queries[k]);
    };
    if (threads <= 1) {
        run(0, n);
        return;
    }
    std::vector<std::thread> pool;
    size_t chunk = (n + threads - 1) / threads;
    for (int t = 1; t < threads; ++t)
        pool.emplace_back(run, std::min(n, t * chunk), std::min(n, (t + 1) * chunk));
    run(0, std::min(n, chunk));
    for (auto& t : pool) t.join();
}

}  // namespace ecoat
