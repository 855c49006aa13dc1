#include "ecoat/lookup.h"

#include <algorithm>
#include <cmath>
#include <thread>
#include <vector>

// The per-image steps of a lookup run a few times for every query: inlined.
#if defined(__GNUC__)
#define ECOAT_INLINE [[gnu::always_inline]] inline
#else
#define ECOAT_INLINE inline
#endif

namespace ecoat {

namespace {

// One axis of the lookup: the lower neighbour, its weight partner and the
// fraction towards the upper one.
struct AxisPosition {
    int lo = 0, hi = 0;
    double frac = 0.0;
    int nearest = 0;
};

ECOAT_INLINE AxisPosition locate(const Axis& axis, double angle_deg)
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

SpecularLobe LookupOptions::resolve(const DatasetHeader& header) const
{
    SpecularLobe lobe = header.specular;
    if (specular_k) lobe.k = *specular_k;
    if (specular_alpha) lobe.alpha = *specular_alpha;
    if (specular_color) lobe.color = *specular_color;
    bool overridden = specular_k || specular_alpha || specular_color;
    switch (specular_fix) {
        case SpecularFix::automatic:
            lobe.enabled = header.specular.enabled || overridden;
            break;
        case SpecularFix::on:
            lobe.enabled = true;
            break;
        case SpecularFix::off:
            lobe.enabled = false;
            break;
    }
    if (header.plan.representation != Representation::btf) lobe.enabled = false;
    return lobe;
}

std::vector<int> btf_shown_slots(const SamplingPlan& plan, const SpecularLobe& lobe)
{
    return lobe.enabled ? btf_specular_replacement() : plan.cell_slot;
}

DatasetEvaluator::DatasetEvaluator(std::shared_ptr<const Dataset> dataset, const LookupOptions& options)
    : dataset_(std::move(dataset)), lobe_(options.resolve(dataset_->header))
{
    if (dataset_->header.plan.representation == Representation::btf) {
        shown_slot_ = btf_shown_slots(dataset_->plan, lobe_);
    }
    const AngularGrid& g = dataset_->plan.grid;
    const Axis* axes[4] = {&g.theta_h, &g.theta_d, &g.phi_d, &g.phi_h};
    const int strides[4] = {g.cell_index(1, 0, 0, 0), g.cell_index(0, 1, 0, 0), g.cell_index(0, 0, 1, 0),
                            g.cell_index(0, 0, 0, 1)};
    for (int k = 0; k < 4; ++k)
        if (axes[k]->count > 1) {
            stride_[varying_count_] = strides[k];
            varying_[varying_count_++] = k;
        }
    wanted_ = {g.theta_d.count > 1, g.phi_h.count > 1, g.phi_d.count > 1, true};
}

ECOAT_INLINE DatasetEvaluator::Spatial DatasetEvaluator::spatial_step(double u, double v) const
{
    const int w = dataset_->header.tile_width, h = dataset_->header.tile_height;
    // Texel coordinates within the tile (u, v wrapped into [0, 1) first), so
    // the lower texel is -1 (the last one, wrapped) at the most.
    double x = (u - std::floor(u)) * w - 0.5, y = (v - std::floor(v)) * h - 0.5;
    double fx = std::floor(x), fy = std::floor(y);
    auto wrap = [](int i, int n) { return i < 0 ? i + n : i >= n ? i - n : i; };
    int x0 = wrap(int(fx), w), x1 = x0 + 1 == w ? 0 : x0 + 1;
    int y0 = wrap(int(fy), h), y1 = y0 + 1 == h ? 0 : y0 + 1;
    Spatial st;
    st.ax = x - fx;
    st.ay = y - fy;
    st.offset = {(size_t(y0) * w + x0) * 3, (size_t(y0) * w + x1) * 3, (size_t(y1) * w + x0) * 3,
                 (size_t(y1) * w + x1) * 3};
    return st;
}

ECOAT_INLINE const float* DatasetEvaluator::tile(int slot) const
{
    return dataset_->texel(slot, 0, 0);
}

ECOAT_INLINE Rgb DatasetEvaluator::spatial(const float* tile, const Spatial& st)
{
    const float *a = tile + st.offset[0], *b = tile + st.offset[1], *c = tile + st.offset[2],
                *d = tile + st.offset[3];
    const double ax = st.ax, ay = st.ay;
    float out[3];
    for (int k = 0; k < 3; ++k)
        out[k] = float((1 - ay) * ((1 - ax) * a[k] + ax * b[k]) + ay * ((1 - ax) * c[k] + ax * d[k]));
    return {out[0], out[1], out[2]};
}

ECOAT_INLINE void DatasetEvaluator::prefetch(const float* tile, const Spatial& st)
{
    for (size_t o : st.offset) __builtin_prefetch(tile + o);
}

ECOAT_INLINE DatasetEvaluator::Blend DatasetEvaluator::blend(const float* const* tiles, const double* weights,
                                                             int n, const Spatial& st)
{
    Blend sum;
    for (int j = 0; j < n; ++j) {
        Rgb c = spatial(tiles[j], st);
        sum.rgb[0] += weights[j] * c.r;
        sum.rgb[1] += weights[j] * c.g;
        sum.rgb[2] += weights[j] * c.b;
        sum.weight += weights[j];
    }
    return sum;
}

void DatasetEvaluator::plan_half_diff(const HalfDiffDeg& a, double u, double v, Reads& r) const
{
    const SamplingPlan& plan = dataset_->plan;
    const AngularGrid& g = plan.grid;
    AxisPosition pos[4] = {locate(g.theta_h, a.theta_h), locate(g.theta_d, a.theta_d),
                           g.phi_d.count > 1 ? locate(g.phi_d, fold_phi_d_deg(a.phi_d)) : AxisPosition{},
                           locate(g.phi_h, a.phi_h)};
    r.found = 0;
    r.lobe = {};
    r.st = spatial_step(u, v);

    // The 2^n corners over the n axes that vary (the others stay at their one
    // sample), over captured cells only, renormalised. A corner's cell is the
    // lower corner's plus, for each axis where it takes the upper neighbour,
    // that axis's step in cells (negative where a periodic axis wraps). Their
    // tiles are prefetched before any is read, so that their cache misses
    // overlap.
    const int base = g.cell_index(pos[0].lo, pos[1].lo, pos[2].lo, pos[3].lo);
    int step[4];
    double frac[4];
    for (int j = 0; j < varying_count_; ++j) {
        const AxisPosition& p = pos[varying_[j]];
        step[j] = (p.hi - p.lo) * stride_[j];
        frac[j] = p.frac;
    }
    for (int corner = 0; corner < (1 << varying_count_); ++corner) {
        double w = 1.0;
        int cell = base;
        for (int j = 0; j < varying_count_; ++j) {
            const bool upper = (corner >> j) & 1;
            cell += upper ? step[j] : 0;
            w *= upper ? frac[j] : 1.0 - frac[j];
        }
        if (w <= 0.0) continue;
        int slot = plan.cell_slot[cell];
        if (slot < 0) continue;
        r.tiles[r.found] = tile(slot);
        r.weights[r.found] = w;
        prefetch(r.tiles[r.found], r.st);
        ++r.found;
    }
    if (r.found == 0) {
        int cell = g.cell_index(pos[0].nearest, pos[1].nearest, pos[2].nearest, pos[3].nearest);
        r.tiles[0] = tile(plan.nearest_slot[cell]);
        r.weights[0] = 1.0;
        prefetch(r.tiles[0], r.st);
        r.found = 1;
    }
}

void DatasetEvaluator::plan_btf(const LookupQuery& q, Reads& r) const
{
    BtfNeighbours li = btf_neighbours(q.wi), lv = btf_neighbours(q.wv);
    r.found = 0;
    r.st = spatial_step(q.u, q.v);
    for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) {
            double w = li.weight[j] * lv.weight[k];
            if (w <= 0.0) continue;
            r.tiles[r.found] = tile(shown_slot_[li.index[j] * kBtfDirections + lv.index[k]]);
            r.weights[r.found] = w;  // the weights sum to 1
            prefetch(r.tiles[r.found], r.st);
            ++r.found;
        }
    r.lobe = lobe_.evaluate(q.wi, q.wv);
}

void DatasetEvaluator::plan(const LookupQuery& q, Reads& r) const
{
    if (q.wi.z <= 0.0 || q.wv.z <= 0.0) {
        r.found = 0;
        r.lobe = {};
        return;
    }
    if (!shown_slot_.empty()) return plan_btf(q, r);
    LookupQuery mapped = q;
    if (const double ior = dataset_->header.plan.refraction_ior; ior > 1.0) {
        // The grid lies inside the clear coat: index with the refracted directions.
        mapped.wi = refract_into(q.wi, ior);
        mapped.wv = refract_into(q.wv, ior);
    }
    plan_mapped(mapped, r);
}

void DatasetEvaluator::plan_mapped(const LookupQuery& q, Reads& r) const
{
    HalfDiffDeg a = half_diff_from_directions(q.wi, q.wv, wanted_);
    // With H on the normal only phi_h + phi_d is defined. Where the grid fixes
    // phi_d and varies phi_h (the anisotropic representations), keep the fixed
    // phi_d and give the rotation of the pair about N to phi_h, as the plan's
    // own samples at theta_h = 0 do.
    const AngularGrid& g = dataset_->plan.grid;
    // H on the normal gives theta_h = 0 exactly (half_diff_from_directions
    // leaves it at 0), so only then is H worked out again.
    if (g.phi_d.kind != AxisKind::fixed || g.phi_h.kind == AxisKind::fixed || a.theta_h != 0.0)
        return plan_half_diff(a, q.u, q.v, r);
    Vec3 h = normalize(normalize(q.wi) + normalize(q.wv));
    if (std::hypot(h.x, h.y) < kPoleEpsilon) {
        Vec3 wi = normalize(q.wi);
        a.phi_d = g.phi_d.fixed_value;
        // wi on the normal too (wi = wv = N): one configuration; phi_h = 0.
        a.phi_h = std::hypot(wi.x, wi.y) < kPoleEpsilon
                      ? 0.0
                      : wrap_degrees(spherical_angles_deg(wi).phi - g.phi_d.fixed_value);
    }
    plan_half_diff(a, q.u, q.v, r);
}

ECOAT_INLINE Rgb DatasetEvaluator::read(const Reads& r)
{
    if (r.found == 0) return r.lobe;
    const Blend sum = blend(r.tiles, r.weights, r.found, r.st);
    return {float(sum.rgb[0] / sum.weight + r.lobe.r), float(sum.rgb[1] / sum.weight + r.lobe.g),
            float(sum.rgb[2] / sum.weight + r.lobe.b)};
}

Rgb DatasetEvaluator::evaluate_half_diff(const HalfDiffDeg& a, double u, double v) const
{
    Reads r;
    plan_half_diff(a, u, v, r);
    return read(r);
}

Rgb DatasetEvaluator::evaluate(const LookupQuery& q) const
{
    Reads r;
    plan(q, r);
    return read(r);
}

void DatasetEvaluator::evaluate_many(std::span<const LookupQuery> queries, std::span<Rgb> results) const
{
    const size_t n = std::min(queries.size(), results.size());
    if (n == 0) return;
    // Query k + 1 is planned (its tiles prefetched) before query k is read.
    Reads reads[2];
    plan(queries[0], reads[0]);
    for (size_t k = 0; k < n; ++k) {
        if (k + 1 < n) plan(queries[k + 1], reads[(k + 1) % 2]);
        results[k] = read(reads[k % 2]);
    }
}

Result<std::shared_ptr<const Evaluator>> open_evaluator(const std::string& spec, std::uint64_t seed,
                                                        const LookupOptions& options)
{
    using R = Result<std::shared_ptr<const Evaluator>>;
    if (auto preset = synth_preset(spec)) {
        auto model = make_coating_model(*preset, seed, options.model_parameters);
        if (!model) return R::failure(model.error());
        return R(std::make_shared<ModelEvaluator>(*model, options.model_pixel));
    }
    auto d = read_dataset(spec);
    if (!d) return R::failure(d.error());
    return R(std::make_shared<DatasetEvaluator>(std::make_shared<const Dataset>(d.take()), options));
}

void evaluate_batch(const Evaluator& evaluator, std::span<const LookupQuery> queries, std::span<Rgb> results,
                    int threads)
{
    const size_t n = std::min(queries.size(), results.size());
    if (threads <= 0) threads = std::max(1u, std::thread::hardware_concurrency());
    threads = static_cast<int>(std::min<size_t>(threads, std::max<size_t>(1, n / 256)));
    auto run = [&](size_t begin, size_t end) {
        evaluator.evaluate_many(queries.subspan(begin, end - begin), results.subspan(begin, end - begin));
    };
    if (threads <= 1) {
        run(0, n);
        return;
    }
    std::vector<std::jthread> pool;  // joined on unwind too: a failed start (EAGAIN) is no terminate()
    size_t chunk = (n + threads - 1) / threads;
    for (int t = 1; t < threads; ++t)
        pool.emplace_back(run, std::min(n, t * chunk), std::min(n, (t + 1) * chunk));
    run(0, std::min(n, chunk));
    for (auto& t : pool) t.join();
}

}  // namespace ecoat

namespace ecoat {

namespace {

// Mean over a grid of tile positions, so fits see the coating, not one pixel.
Rgb tile_mean(const Evaluator& ev, Vec3 wi, Vec3 wv, int grid)
{
    double acc[3] = {0, 0, 0};
    for (int y = 0; y < grid; ++y)
        for (int x = 0; x < grid; ++x) {
            Rgb c = ev.evaluate({wi, wv, (x + 0.5) / grid, (y + 0.5) / grid});
            acc[0] += c.r;
            acc[1] += c.g;
            acc[2] += c.b;
        }
    double n = double(grid) * grid;
    return {float(acc[0] / n), float(acc[1] / n), float(acc[2] / n)};
}

Rgb minus(Rgb a, Rgb b)
{
    return {a.r - b.r, a.g - b.g, a.b - b.b};
}

}  // namespace

SpecularLobe fit_btf_specular(const Dataset& dataset, const CoatingModel* truth)
{
    // A non-owning view: the evaluator must not copy the texels.
    std::shared_ptr<const Dataset> view(std::shared_ptr<const Dataset>{}, &dataset);
    LookupOptions fixed_without_lobe;
    fixed_without_lobe.specular_fix = LookupOptions::SpecularFix::on;
    fixed_without_lobe.specular_k = 0.0;
    DatasetEvaluator fixed(view, fixed_without_lobe);
    std::vector<LobeSample> samples;
    if (truth) {
        ModelEvaluator model(
            std::shared_ptr<const CoatingModel>(std::shared_ptr<const CoatingModel>{}, truth));
        const double offsets[] = {0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 18.0, 25.0};
        for (double theta_i = 5.0; theta_i <= 70.0; theta_i += 7.5)
            for (double phi_i : {0.0, 100.0, 230.0}) {
                Vec3 wi = direction_deg(theta_i, phi_i);
                for (double off : offsets)
                    for (double turn : {0.0, 90.0, 180.0, 270.0}) {
                        // The camera off the mirror direction by `off` degrees.
                        SphericalDeg m{theta_i, wrap_degrees(phi_i + 180.0)};
                        Vec3 wm = direction_deg(m.theta, m.phi);
                        Vec3 axis =
                            normalize(cross(wm, std::fabs(wm.z) > 0.9 ? Vec3{1, 0, 0} : Vec3{0, 0, 1}));
                        Vec3 side = cross(wm, axis);
                        double a = off * kDegToRad, t = turn * kDegToRad;
                        Vec3 wv = normalize(std::cos(a) * wm +
                                            std::sin(a) * (std::cos(t) * axis + std::sin(t) * side));
                        if (wv.z <= 0.02) continue;
                        samples.push_back(
                            {wi, wv, minus(tile_mean(model, wi, wv, 6), tile_mean(fixed, wi, wv, 6))});
                    }
            }
    } else {
        LookupOptions raw_options;
        raw_options.specular_fix = LookupOptions::SpecularFix::off;
        DatasetEvaluator raw(view, raw_options);
        const auto& dirs = btf_ring_directions();
        for (int i = 1; i < kBtfDirections; ++i) {
            Vec3 wi = direction_deg(dirs[i].theta, dirs[i].phi);
            Vec3 r = 2.0 * wi.z * Vec3{0, 0, 1} - wi;
            // The light's off-specular level: cameras 35 to 50 degrees off the mirror.
            double base[3] = {0, 0, 0};
            int nb = 0;
            std::vector<std::pair<Vec3, Rgb>> near;
            for (int v = 0; v < kBtfDirections; ++v) {
                Vec3 wv = direction_deg(dirs[v].theta, dirs[v].phi);
                double c = dot(r, wv);
                Rgb value = tile_mean(raw, wi, wv, 6);
                if (c >= std::cos(30.0 * kDegToRad)) near.emplace_back(wv, value);
                if (c <= std::cos(35.0 * kDegToRad) && c >= std::cos(50.0 * kDegToRad)) {
                    base[0] += value.r;
                    base[1] += value.g;
                    base[2] += value.b;
                    ++nb;
                }
            }
            if (nb == 0) continue;
            Rgb level{float(base[0] / nb), float(base[1] / nb), float(base[2] / nb)};
            for (const auto& [wv, value] : near) {
                Rgb e = minus(value, level);
                samples.push_back({wi, wv, {std::max(e.r, 0.f), std::max(e.g, 0.f), std::max(e.b, 0.f)}});
            }
        }
    }
    return fit_specular_lobe(samples);
}

}  // namespace ecoat
