#include "ecoat/native_fit.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <random>
#include <thread>

#include "core/shading.h"
#include "ecoat/lookup.h"

namespace ecoat {

namespace {

// The fit's grids: flake roughness (Blender's), the flake normal's tilt from
// the surface normal (degrees) and, for data that know azimuths, its azimuth.
constexpr std::array<double, 9> kRoughness = {0.06, 0.1, 0.15, 0.2, 0.27, 0.35, 0.45, 0.6, 0.8};
constexpr double kTiltStep = 2.5, kMaxTilt = 70.0;
constexpr int kTilts = int(kMaxTilt / kTiltStep) + 1;
constexpr double kAzimuthStep = 15.0;
constexpr int kAzimuths = int(360.0 / kAzimuthStep);
constexpr int kRingAzimuths = 12;  // an isotropic flake's energy: the mean over its azimuths
constexpr double kMaxElevation = 87.0;

double luminance(double r, double g, double b)
{
    return 0.2126 * r + 0.7152 * g + 0.0722 * b;
}

// Cycles' Glossy BSDF with the Beckmann distribution (no Fresnel) for unit
// wi, wv in the local frame: D G2 / (4 cos_i cos_o), D = exp(-tan^2 theta_h /
// alpha^2) / (pi alpha^2 cos^4 theta_h), the height-correlated Smith G2 =
// 1 / (1 + Lambda_i + Lambda_o) with Cycles' rational Lambda in
// a = 1 / (alpha tan theta) (0 from a = 1.6 on).
double cycles_beckmann_reflection(double alpha, Vec3 wi, Vec3 wv)
{
    if (wi.z <= 0.0 || wv.z <= 0.0) return 0.0;
    const double alpha2 = alpha * alpha;
    auto lambda = [alpha2](double c) {
        const double tan2 = std::fmax(0.0, 1.0 - c * c) / std::fmax(c * c, 1e-300);
        if (!(tan2 > 0.0)) return 0.0;
        const double a = 1.0 / std::sqrt(alpha2 * tan2);
        return a > 1.6 ? 0.0 : ((0.396 * a - 1.259) * a + 1.0) / ((2.181 * a + 3.535) * a);
    };
    const Vec3 h = normalize(wi + wv);
    const double c2 = h.z * h.z;
    if (!(c2 > 0.0)) return 0.0;
    const double d = std::exp(-(1.0 - c2) / (c2 * alpha2)) / (kPi * alpha2 * c2 * c2);
    return d / (1.0 + lambda(wi.z) + lambda(wv.z)) / (4.0 * wi.z * wv.z);
}

// What a Glossy BSDF (GGX, or Beckmann) about normal n shows as the data's
// BRDF (the header's formula); 0 where either direction is below the surface
// or the flake.
double flake_brdf(Vec3 n, double alpha, Vec3 wi, Vec3 wv, bool beckmann = false)
{
    const double ci = dot(n, wi), co = dot(n, wv);
    if (ci <= 0.0 || co <= 0.0 || wi.z <= 0.0 || wv.z <= 0.0) return 0.0;
    const Vec3 t = normalize(cross(std::fabs(n.x) > 0.9 ? Vec3{0, 1, 0} : Vec3{1, 0, 0}, n));
    const Vec3 b = cross(n, t);
    const Vec3 li{dot(wi, t), dot(wi, b), ci}, lv{dot(wv, t), dot(wv, b), co};
    return (beckmann ? cycles_beckmann_reflection(alpha, li, lv)
                     : shading::cycles_ggx_reflection(alpha, li, lv)) *
           ci / wi.z;
}

// The directions a captured pair stands for: sums over the images weighted by
// it approximate integrals over the directions (the plans are dense at the
// highlight, so plain sums would make a broad flake lobe that matches a
// narrow excess far too strong). Half-difference grids: the cell's span in
// each varying angle with the Jacobian dwi dwv = 4 cos(theta_d) sin(theta_d)
// sin(theta_h) dtheta_h dtheta_d dphi_h dphi_d; a BTF: the solid angles of
// its two directions' ring cells.
double axis_span(const Axis& a, double value_deg, double& lo, double& hi)
{
    switch (a.kind) {
        case AxisKind::fixed:
            lo = hi = value_deg;
            return 0.0;
        case AxisKind::square_root: {
            const double n = a.count, k = a.continuous_index(value_deg);
            auto at = [n](double x) {
                x = std::clamp(x, 0.0, n);
                return 90.0 * (x / n) * (x / n);
            };
            lo = at(k - 0.5);
            hi = at(k + 0.5);
            return hi - lo;
        }
        case AxisKind::uniform:
        case AxisKind::periodic:
            lo = value_deg - 0.5 * a.step;
            hi = value_deg + 0.5 * a.step;
            if (a.kind == AxisKind::uniform) lo = std::max(0.0, lo), hi = std::min(90.0, hi);
            return hi - lo;
    }
    return 0.0;
}

double ring_cell_solid_angle(double theta_deg)
{
    constexpr int kAzimuthsPerRing[ECOAT_BTF_RINGS] = ECOAT_BTF_RING_AZIMUTHS;
    const int ring =
        std::clamp(int(std::lround(theta_deg / ECOAT_BTF_RING_STEP_DEG)), 0, ECOAT_BTF_RINGS - 1);
    const double half = 0.5 * ECOAT_BTF_RING_STEP_DEG;
    return 2.0 * kPi *
           (std::cos(std::max(0.0, theta_deg - half) * kDegToRad) -
            std::cos((theta_deg + half) * kDegToRad)) /
           kAzimuthsPerRing[ring];
}

double pair_measure(const SamplingPlan& plan, const Sample& p)
{
    if (plan.options.representation == Representation::btf)
        return ring_cell_solid_angle(p.theta_i) * ring_cell_solid_angle(p.theta_v);
    const AngularGrid& g = plan.grid;
    double lo, hi, m = 1.0;
    if (axis_span(g.theta_h, p.theta_h, lo, hi) > 0.0)
        m *= std::cos(lo * kDegToRad) - std::cos(hi * kDegToRad);
    if (axis_span(g.theta_d, p.theta_d, lo, hi) > 0.0)
        m *= 0.5 * (std::pow(std::sin(hi * kDegToRad), 2) - std::pow(std::sin(lo * kDegToRad), 2));
    if (axis_span(g.phi_d, p.phi_d, lo, hi) > 0.0) m *= (hi - lo) * kDegToRad;
    if (axis_span(g.phi_h, p.phi_h, lo, hi) > 0.0) m *= (hi - lo) * kDegToRad;
    return m;
}

// A captured pair, its weight: the directions it stands for times cos_i cos_v
// (how much it lights a pixel), for every sum of energy and error; and
// cos_i cos_v alone, for where a texel's excess lies (its mean half vector
// and spread, which the dense sampling at the highlight resolves best).
struct Pair {
    int slot;
    Vec3 wi, wv, h;  // h: the half vector, or for isotropic data its tilt in the x-z plane
    double w, cos_w;
};

std::vector<Pair> captured_pairs(const SamplingPlan& plan, bool isotropic)
{
    std::vector<Pair> out;
    for (int s = 0; s < int(plan.samples.size()); ++s) {
        const Sample& p = plan.samples[size_t(s)];
        if (p.theta_i > kMaxElevation || p.theta_v > kMaxElevation) continue;
        const Vec3 wi = direction_deg(p.theta_i, p.phi_i), wv = direction_deg(p.theta_v, p.phi_v);
        Vec3 h = normalize(wi + wv);
        if (isotropic) h = {std::sqrt(h.x * h.x + h.y * h.y), 0.0, h.z};
        out.push_back({s, wi, wv, h, pair_measure(plan, p) * wi.z * wv.z, wi.z * wv.z});
    }
    return out;
}

bool is_isotropic(const SamplingPlan& plan)
{
    const Representation r = plan.options.representation;
    return r == Representation::isotropic || r == Representation::bivariate_isotropic;
}

// A texel's own number in [0, 1): splitmix64 of its index and the seed.
double texel_random(std::uint64_t index, std::uint64_t seed)
{
    std::uint64_t z = index * 0x9E3779B97F4A7C15ull + seed * 0xBF58476D1CE4E5B9ull + 1;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return double(z >> 11) * 0x1.0p-53;
}

// The base's colour table at facing f, read as Blender's Image Texture reads
// it (linear between bin centres, extended at the ends).
double view_factor(const std::vector<Rgb>& table, double facing, int channel)
{
    if (table.empty()) return 1.0;
    const double x = std::clamp(facing, 0.0, 1.0) * double(table.size()) - 0.5;
    const int k0 = std::clamp(int(std::floor(x)), 0, int(table.size()) - 1);
    const int k1 = std::min(k0 + 1, int(table.size()) - 1);
    const double t = std::clamp(x - std::floor(x), 0.0, 1.0) * (x >= 0.0 ? 1.0 : 0.0);
    auto at = [&](int k) {
        const Rgb& c = table[size_t(k)];
        return channel == 0 ? c.r : channel == 1 ? c.g : c.b;
    };
    return at(k0) + (at(k1) - at(k0)) * t;
}

// rows(i0, i1) for the items [i0, i1) of [0, n), split over `threads` threads
// (0: all cores).
template <typename Rows>
void over_threads(size_t n, int threads, const Rows& rows)
{
    if (threads <= 0) threads = int(std::max(1u, std::thread::hardware_concurrency()));
    const size_t workers = std::clamp(size_t(threads), size_t(1), std::max(size_t(1), n));
    std::vector<std::jthread> pool;  // joined on unwind too: a failed start (EAGAIN) is no terminate()
    for (size_t w = 0; w < workers; ++w) pool.emplace_back(rows, n * w / workers, n * (w + 1) / workers);
    for (auto& th : pool) th.join();
}

// The model's sums over the captured pairs for each normal and roughness of
// the grid: the energy (what a colour of 1 shows in all), and the half
// vectors weighted by the BRDF (how far the lobe spreads over the pairs).
struct ModelTable {
    int azimuths = 1;
    std::vector<double> energy, weight;
    std::vector<Vec3> spread;
    size_t index(int k, int j, size_t m) const
    {
        return (size_t(k) * size_t(azimuths) + size_t(j)) * kRoughness.size() + m;
    }
};

// Only the normals some texel takes are worked out (`needed`, per tilt and
// azimuth): a tile's flakes use a few of the grid's normals.
ModelTable model_table(const std::vector<Pair>& pairs, const std::vector<char>& needed, int threads)
{
    ModelTable t;
    t.azimuths = kAzimuths;
    const size_t n = size_t(kTilts) * size_t(t.azimuths) * kRoughness.size();
    t.energy.assign(n, 0.0);
    t.weight.assign(n, 0.0);
    t.spread.assign(n, Vec3{0, 0, 0});
    std::vector<int> normals;
    for (int kj = 0; kj < kTilts * t.azimuths; ++kj)
        if (needed[size_t(kj)]) normals.push_back(kj);
    auto rows = [&](size_t q0, size_t q1) {
        for (size_t q = q0; q < q1; ++q) {
            const int k = normals[q] / t.azimuths, j = normals[q] % t.azimuths;
            const Vec3 normal = direction_deg(k * kTiltStep, j * kAzimuthStep);
            for (size_t m = 0; m < kRoughness.size(); ++m) {
                const double alpha = kRoughness[m] * kRoughness[m];
                const size_t at = t.index(k, j, m);
                for (const Pair& p : pairs) {
                    const double g = flake_brdf(normal, alpha, p.wi, p.wv);
                    t.energy[at] += p.w * g;
                    t.weight[at] += p.cos_w * g;
                    t.spread[at] = t.spread[at] + (p.cos_w * g) * p.h;
                }
            }
        }
    };
    over_threads(normals.size(), threads, rows);
    return t;
}

// Isotropic data: per tilt, roughness and pair, the flake's BRDF's mean over
// its azimuths and the mean of its square.
struct RingTable {
    size_t pairs = 0;
    std::vector<float> mean, square;
    size_t index(int k, size_t m) const { return (size_t(k) * kRoughness.size() + m) * pairs; }
};

RingTable ring_table(const std::vector<Pair>& pairs, int threads)
{
    RingTable t;
    t.pairs = pairs.size();
    t.mean.assign(size_t(kTilts) * kRoughness.size() * t.pairs, 0.f);
    t.square.assign(t.mean.size(), 0.f);
    auto rows = [&](size_t k0, size_t k1) {
        for (int k = int(k0); k < int(k1); ++k) {
            Vec3 ring[kRingAzimuths];
            for (int q = 0; q < kRingAzimuths; ++q)
                ring[q] = direction_deg(k * kTiltStep, q * 360.0 / kRingAzimuths);
            for (size_t m = 0; m < kRoughness.size(); ++m) {
                const double alpha = kRoughness[m] * kRoughness[m];
                for (size_t p = 0; p < t.pairs; ++p) {
                    double sum = 0.0, sum2 = 0.0;
                    for (int q = 0; q < kRingAzimuths; ++q) {
                        const double g =
                            flake_brdf(ring[q], alpha, pairs[p].wi, pairs[p].wv, /*beckmann=*/true);
                        sum += g;
                        sum2 += g * g;
                    }
                    t.mean[t.index(k, m) + p] = float(sum / kRingAzimuths);
                    t.square[t.index(k, m) + p] = float(sum2 / kRingAzimuths);
                }
            }
        }
    };
    over_threads(size_t(kTilts), threads, rows);
    return t;
}

// A BTF with the specular fix: Measured adds the fix's lobe,
// k mix(c_s, 1, w) (R.v)^alpha, to every texel, and Native's Glossy carries
// it. At normal incidence the lobe is k c_s cos^alpha about the mirror
// direction, of albedo k c_s 2 pi / (alpha + 2); a narrow GGX of colour c and
// alpha a has albedo about c and peak c / (4 pi a^2): both agree at
// a^2 = 1 / (2 (alpha + 2)). The Glossy's colour is the sum of the base's and
// the lobe's, its alpha their mean weighted by the colours' luminance.
ClosureFit with_specular_lobe(ClosureFit base, const SpecularLobe& lobe)
{
    if (!lobe.enabled || !(lobe.k > 0.0)) return base;
    const double albedo = lobe.k * 2.0 * kPi / (lobe.alpha + 2.0);
    const double a_lobe = std::sqrt(1.0 / (2.0 * (lobe.alpha + 2.0)));
    const double a_base = base.glossy_roughness * base.glossy_roughness;
    const double y_base = luminance(base.glossy.r, base.glossy.g, base.glossy.b),
                 y_lobe = albedo * luminance(lobe.color.r, lobe.color.g, lobe.color.b);
    if (!(y_base + y_lobe > 0.0)) return base;
    base.glossy_roughness = std::sqrt((y_base * a_base + y_lobe * a_lobe) / (y_base + y_lobe));
    base.glossy = {float(base.glossy.r + albedo * lobe.color.r), float(base.glossy.g + albedo * lobe.color.g),
                   float(base.glossy.b + albedo * lobe.color.b)};
    return base;
}

// Per facing bin, what the data's lower envelope (and a BTF's specular lobe:
// Measured's floor under the flakes) asks of the base's diffuse and glossy
// (the coat's share taken off) over what they give.
std::vector<Rgb> view_color_table(const ClosureFit& base, const std::vector<Pair>& pairs,
                                  std::span<const Rgb> lows, const SpecularLobe& lobe)
{
    ClosureFit coat_only = base;
    coat_only.diffuse = {};
    coat_only.glossy = {};
    ClosureFit lobes = base;
    lobes.coat_weight = 0.0;
    std::vector<std::array<double, 6>> sums(kViewColorBins, std::array<double, 6>{0, 0, 0, 0, 0, 0});
    for (const Pair& p : pairs) {
        const Rgb coat = closure_fit_brdf(coat_only, p.wi, p.wv), model = closure_fit_brdf(lobes, p.wi, p.wv);
        const Rgb low = lows[size_t(p.slot)], l = lobe.evaluate(p.wi, p.wv);
        const double w = p.w;
        const int bin = std::clamp(int((1.0 - p.wv.z) * kViewColorBins), 0, kViewColorBins - 1);
        const double target[3] = {low.r + l.r - coat.r, low.g + l.g - coat.g, low.b + l.b - coat.b};
        const double given[3] = {model.r, model.g, model.b};
        if (!std::isfinite(target[0] + target[1] + target[2])) continue;
        for (int c = 0; c < 3; ++c) {
            sums[size_t(bin)][size_t(c)] += w * target[c];
            sums[size_t(bin)][size_t(c) + 3] += w * given[c];
        }
    }
    std::vector<Rgb> table(kViewColorBins);
    std::vector<bool> known(kViewColorBins, false);
    for (int k = 0; k < kViewColorBins; ++k) {
        const auto& s = sums[size_t(k)];
        const double given = s[3] + s[4] + s[5];
        if (!(given > 1e-12)) continue;
        auto ratio = [&](int c) {
            const double g = s[size_t(c) + 3];
            return float(g > 1e-12 ? std::clamp(s[size_t(c)] / g, 0.0, 4.0) : 1.0);
        };
        table[size_t(k)] = {ratio(0), ratio(1), ratio(2)};
        known[size_t(k)] = true;
    }
    // Bins no image looked from take their nearest neighbour's value.
    for (int k = 0; k < kViewColorBins; ++k) {
        if (known[size_t(k)]) continue;
        int best = -1;
        for (int d = 1; d < kViewColorBins && best < 0; ++d) {
            if (k - d >= 0 && known[size_t(k - d)])
                best = k - d;
            else if (k + d < kViewColorBins && known[size_t(k + d)])
                best = k + d;
        }
        table[size_t(k)] = best >= 0 ? table[size_t(best)] : Rgb{1.f, 1.f, 1.f};
    }
    return table;
}

}  // namespace

Rgb lower_envelope(const float* tile, size_t texels)
{
    if (texels == 0) return {};
    std::vector<float> values(texels);
    const size_t at = size_t(0.02 * double(texels - 1));
    float out[3];
    for (int c = 0; c < 3; ++c) {
        for (size_t k = 0; k < texels; ++k) values[k] = tile[k * 3 + size_t(c)];
        std::nth_element(values.begin(), values.begin() + long(at), values.end());
        out[c] = std::isfinite(values[at]) ? std::max(0.f, values[at]) : 0.f;
    }
    return {out[0], out[1], out[2]};
}

NativeAccumulator::NativeAccumulator(const SamplingPlan& plan, int tile_width, int tile_height,
                                     const SpecularLobe& lobe)
    : plan_(plan),
      width_(tile_width),
      height_(tile_height),
      isotropic_(is_isotropic(plan)),
      sums_(size_t(tile_width) * size_t(tile_height)),
      pair_of_slot_(plan.samples.size(), -1)
{
    if (plan.options.representation == Representation::btf && lobe.enabled) {
        lobe_ = lobe;
        shown_ = btf_shown_slots(plan, lobe);
        shown_by_.resize(plan.samples.size());
        for (size_t s = 0; s < shown_.size(); ++s)
            if (shown_[s] >= 0 && size_t(shown_[s]) < shown_by_.size())
                shown_by_[size_t(shown_[s])].push_back(int(s));
    }
    if (!isotropic_) return;
    for (const Pair& p : captured_pairs(plan, true)) pair_of_slot_[size_t(p.slot)] = int(pairs_++);
    excess_.assign(sums_.size() * pairs_, 0.f);
}

void NativeAccumulator::add(int slot, const float* tile, Rgb low)
{
    if (slot < 0 || slot >= int(plan_.samples.size())) return;
    if (shown_by_.empty()) return add_pair(slot, tile, low);
    for (int pair : shown_by_[size_t(slot)]) add_pair(pair, tile, low);
}

// Pair `slot` showing `tile`.
void NativeAccumulator::add_pair(int slot, const float* tile, Rgb low)
{
    const Sample& p = plan_.samples[size_t(slot)];
    if (p.theta_i > kMaxElevation || p.theta_v > kMaxElevation) return;
    const Vec3 wi = direction_deg(p.theta_i, p.phi_i), wv = direction_deg(p.theta_v, p.phi_v);
    const double cos_w = wi.z * wv.z, w = pair_measure(plan_, p) * cos_w;
    Vec3 h = normalize(wi + wv);
    if (isotropic_) h = {std::sqrt(h.x * h.x + h.y * h.y), 0.0, h.z};
    const double lo[3] = {low.r, low.g, low.b};
    for (size_t k = 0; k < sums_.size(); ++k) {
        double r[3];
        for (int c = 0; c < 3; ++c) r[c] = std::max(0.0, double(tile[k * 3 + size_t(c)]) - lo[c]);
        const double y = luminance(r[0], r[1], r[2]);
        if (!std::isfinite(y) || y <= 0.0) continue;
        Sums& s = sums_[k];
        if (isotropic_) excess_[k * pairs_ + size_t(pair_of_slot_[size_t(slot)])] = float(y);
        s.weight += w * y;
        s.spread_weight += cos_w * y;
        s.h1 = s.h1 + (cos_w * y) * h;
        s.h2 = s.h2 + (cos_w * y * y) * h;
        for (int c = 0; c < 3; ++c) s.rgb[c] += w * r[c];
    }
}

namespace {
void fit_isotropic_flakes(NativeFit& fit, const std::vector<NativeAccumulator::Sums>& sums,
                          const std::vector<float>& excess, const std::vector<Pair>& pairs,
                          std::uint64_t seed, int threads);
}  // namespace

NativeFit NativeAccumulator::finish(const ClosureFit& base, std::span<const Rgb> lows, std::uint64_t seed,
                                    int threads) const
{
    NativeFit fit;
    fit.base = with_specular_lobe(base, lobe_);
    fit.width = width_;
    fit.height = height_;
    const std::vector<Pair> pairs = captured_pairs(plan_, isotropic_);
    // The lower envelope of the image each pair shows.
    std::vector<Rgb> shown_lows(lows.begin(), lows.end());
    for (size_t s = 0; s < shown_.size() && s < shown_lows.size(); ++s)
        if (shown_[s] >= 0 && size_t(shown_[s]) < lows.size()) shown_lows[s] = lows[size_t(shown_[s])];
    fit.view_color = view_color_table(fit.base, pairs, shown_lows, lobe_);
    fit.flakes.assign(sums_.size(), FlakeTexel{});
    if (pairs.empty()) return fit;
    if (isotropic_) {
        fit.beckmann_flakes = true;
        fit_isotropic_flakes(fit, sums_, excess_, pairs, seed, threads);
        return fit;
    }
    // Each texel's normal on the grid: the excess-squared-weighted mean half vector.
    struct Normal {
        double tilt = 0.0, azimuth = 0.0;
        int ki = -1, ji = 0;
    };
    std::vector<Normal> normals(sums_.size());
    std::vector<char> needed(size_t(kTilts) * size_t(kAzimuths), 0);
    for (size_t k = 0; k < sums_.size(); ++k) {
        const Sums& s = sums_[k];
        if (!(s.weight > 0.0) || !(length(s.h2) > 0.0)) continue;
        const SphericalDeg a = spherical_angles_deg(s.h2);
        Normal& n = normals[k];
        n.tilt = std::clamp(a.theta, 0.0, kMaxTilt);
        n.azimuth = a.phi;
        n.ki = std::clamp(int(std::lround(n.tilt / kTiltStep)), 0, kTilts - 1);
        n.ji = int(std::lround(n.azimuth / kAzimuthStep)) % kAzimuths;
        needed[size_t(n.ki) * size_t(kAzimuths) + size_t(n.ji)] = 1;
    }
    const ModelTable table = model_table(pairs, needed, threads);
    for (size_t k = 0; k < sums_.size(); ++k) {
        const Sums& s = sums_[k];
        FlakeTexel& f = fit.flakes[k];
        if (normals[k].ki < 0) continue;
        const double tilt = normals[k].tilt, azimuth = normals[k].azimuth;
        const int ki = normals[k].ki, ji = normals[k].ji;
        // The roughness whose lobe spreads over the pairs as the texel's
        // excess does (the mean resultant length of its half vectors).
        const double data_spread = length(s.h1) / s.spread_weight;
        size_t best = 0;
        double best_gap = 1e300;
        for (size_t m = 0; m < kRoughness.size(); ++m) {
            const size_t at = table.index(ki, ji, m);
            if (!(table.weight[at] > 0.0)) continue;
            const double gap = std::fabs(length(table.spread[at]) / table.weight[at] - data_spread);
            if (gap < best_gap) {
                best_gap = gap;
                best = m;
            }
        }
        const double energy = table.energy[table.index(ki, ji, best)];
        if (!(energy > 0.0)) continue;
        f.normal = direction_deg(tilt, azimuth);
        f.roughness = kRoughness[best];
        auto colour = [&](int c) { return float(std::min(1e4, s.rgb[c] / energy)); };
        f.color = {colour(0), colour(1), colour(2)};
    }
    return fit;
}

namespace {

void fit_isotropic_flakes(NativeFit& fit, const std::vector<NativeAccumulator::Sums>& sums_,
                          const std::vector<float>& excess_, const std::vector<Pair>& pairs,
                          std::uint64_t seed, int threads)
{
    const size_t pairs_ = pairs.size();
    const RingTable table = ring_table(pairs, threads);
    // Per tilt and roughness, the sum over the pairs that does not depend on
    // the texel: the mean of the lobe's square over its azimuths.
    std::vector<double> power(size_t(kTilts) * kRoughness.size());
    for (int ki = 0; ki < kTilts; ++ki)
        for (size_t m = 0; m < kRoughness.size(); ++m)
            for (size_t p = 0; p < pairs_; ++p)
                power[size_t(ki) * kRoughness.size() + m] +=
                    pairs[p].w * table.square[table.index(ki, m) + p];
    // Each texel: the tilt and roughness of least expected squared error
    // over its random azimuth at the best strength c,
    //   sum w (r^2 - 2 c r mean + c^2 square),
    // least at c = sum w r mean / sum w square, where it is
    // sum w r^2 - c sum w r mean; then the strength that keeps the excess's
    // sum over the pairs, so that far away the flakes give the data's mean
    // (the least-squares strength is shrunk by the variance: 13% dark on utp).
    auto texels = [&](size_t k0, size_t k1) {
        for (size_t k = k0; k < k1; ++k) {
            const NativeAccumulator::Sums& s = sums_[k];
            FlakeTexel& f = fit.flakes[k];
            if (!(s.weight > 0.0)) continue;
            const float* r = excess_.data() + k * pairs_;
            double best_error = 1e300, best_c = 0.0;
            int best_k = 0;
            size_t best_m = 0;
            for (int ki = 0; ki < kTilts; ++ki)
                for (size_t m = 0; m < kRoughness.size(); ++m) {
                    const size_t at = size_t(ki) * kRoughness.size() + m;
                    const float* mean = table.mean.data() + table.index(ki, m);
                    double cross = 0.0;
                    for (size_t p = 0; p < pairs_; ++p) cross += pairs[p].w * double(r[p]) * mean[p];
                    if (!(power[at] > 0.0)) continue;
                    const double c = cross / power[at];
                    const double error = -cross * c;  // sum r^2 left out: the same for every candidate
                    if (error < best_error) {
                        best_error = error;
                        best_c = c;
                        best_k = ki;
                        best_m = m;
                    }
                }
            if (!(best_c > 0.0)) continue;
            const float* mean = table.mean.data() + table.index(best_k, best_m);
            double energy = 0.0;
            for (size_t p = 0; p < pairs_; ++p) energy += pairs[p].w * mean[p];
            if (!(energy > 0.0)) continue;
            best_c = s.weight / energy;
            f.normal = direction_deg(best_k * kTiltStep, 360.0 * texel_random(k, seed));
            f.roughness = kRoughness[best_m];
            // The colour: the strength in luminance, the excess's own chromaticity.
            const double scale = best_c / std::max(luminance(s.rgb[0], s.rgb[1], s.rgb[2]), 1e-30);
            auto colour = [&](int c) { return float(std::min(1e4, s.rgb[c] * scale)); };
            f.color = Rgb{colour(0), colour(1), colour(2)};
        }
    };
    over_threads(sums_.size(), threads, texels);
}

}  // namespace

Rgb native_brdf(const NativeFit& fit, int x, int y, Vec3 wi, Vec3 wv)
{
    if (wi.z <= 0.0 || wv.z <= 0.0) return {};
    ClosureFit lobes = fit.base, coat = fit.base;
    lobes.coat_weight = 0.0;
    coat.diffuse = {};
    coat.glossy = {};
    const Rgb l = closure_fit_brdf(lobes, wi, wv), c = closure_fit_brdf(coat, wi, wv);
    const double facing = 1.0 - wv.z;
    const FlakeTexel& f = fit.flakes[size_t(y) * size_t(fit.width) + size_t(x)];
    const double g = (f.color.r > 0.f || f.color.g > 0.f || f.color.b > 0.f)
                         ? flake_brdf(f.normal, f.roughness * f.roughness, wi, wv, fit.beckmann_flakes)
                         : 0.0;
    auto channel = [&](double lobe, double co, double flake, int k) {
        return float(lobe * view_factor(fit.view_color, facing, k) + co + flake * g);
    };
    return {channel(l.r, c.r, f.color.r, 0), channel(l.g, c.g, f.color.g, 1),
            channel(l.b, c.b, f.color.b, 2)};
}

NativeFit statistical_flakes(const NativeFit& direct, std::uint64_t seed)
{
    NativeFit out = direct;
    const size_t n = direct.flakes.size();
    std::mt19937_64 rng(seed);
    std::vector<size_t> tilts(n), looks(n);
    for (size_t k = 0; k < n; ++k) tilts[k] = looks[k] = k;
    std::shuffle(tilts.begin(), tilts.end(), rng);
    std::shuffle(looks.begin(), looks.end(), rng);
    std::uniform_real_distribution<double> turn(0.0, 360.0);
    for (size_t k = 0; k < n; ++k) {
        const double tilt = std::acos(std::clamp(direct.flakes[tilts[k]].normal.z, -1.0, 1.0)) * kRadToDeg;
        out.flakes[k].normal = direction_deg(tilt, turn(rng));
        out.flakes[k].color = direct.flakes[looks[k]].color;
        out.flakes[k].roughness = direct.flakes[looks[k]].roughness;
    }
    return out;
}

NativeError native_fit_error(const Dataset& d, const NativeFit& fit)
{
    const int tw = d.header.tile_width, th = d.header.tile_height;
    const SpecularLobe lobe = LookupOptions{}.resolve(d.header);
    const std::vector<int> shown = d.plan.options.representation == Representation::btf
                                       ? btf_shown_slots(d.plan, lobe)
                                       : d.plan.cell_slot;
    double err = 0.0, ref = 0.0, mean_err = 0.0, mean_ref = 0.0;
    for (const Pair& p : captured_pairs(d.plan, false)) {
        const double w = p.w;
        const Rgb l = lobe.evaluate(p.wi, p.wv);
        const int slot =
            d.plan.options.representation == Representation::btf ? shown[size_t(p.slot)] : p.slot;
        double data_sum = 0.0, model_sum = 0.0;
        for (int y = 0; y < th; ++y)
            for (int x = 0; x < tw; ++x) {
                const float* v = d.texel(slot, x, y);
                const Rgb m = native_brdf(fit, x, y, p.wi, p.wv);
                const double dv = luminance(v[0] + l.r, v[1] + l.g, v[2] + l.b),
                             mv = luminance(m.r, m.g, m.b);
                err += w * (dv - mv) * (dv - mv);
                ref += w * dv * dv;
                data_sum += dv;
                model_sum += mv;
            }
        const double texels = double(tw) * th;
        mean_err += w * (data_sum - model_sum) * (data_sum - model_sum) / (texels * texels);
        mean_ref += w * data_sum * data_sum / (texels * texels);
    }
    return {ref > 0.0 ? std::sqrt(err / ref) : 0.0, mean_ref > 0.0 ? std::sqrt(mean_err / mean_ref) : 0.0};
}

ClosureFit fit_base(const Dataset& layout, const std::vector<Rgb>& lows, const LookupOptions& options)
{
    auto lower = mean_tile_dataset(layout, lows);
    if (!lower) return {};
    DatasetEvaluator evaluator(std::make_shared<Dataset>(std::move(*lower)), options);
    const double ior = layout.header.plan.refraction_ior > 1.0 ? layout.header.plan.refraction_ior : 1.5;
    return fit_closures(evaluator, fit_directions(layout.plan), ior);
}

NativeFit fit_native(const Dataset& d, std::uint64_t seed)
{
    const size_t texels = size_t(d.header.tile_width) * size_t(d.header.tile_height);
    NativeAccumulator acc(d.plan, d.header.tile_width, d.header.tile_height,
                          LookupOptions{}.resolve(d.header));
    std::vector<Rgb> lows(size_t(d.slot_count()));
    for (int s = 0; s < d.slot_count(); ++s) {
        const float* tile = d.texel(s, 0, 0);
        lows[size_t(s)] = lower_envelope(tile, texels);
        acc.add(s, tile, lows[size_t(s)]);
    }
    const ClosureFit base = fit_base(d, lows, LookupOptions{});
    return acc.finish(base, lows, seed);
}

}  // namespace ecoat
