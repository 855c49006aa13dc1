// The physically motivated coating: our virtual gonioreflectometer.
//
// Layers, top to bottom:
//   * a clear coat: dielectric Fresnel reflection (index `coat_ior`) with a
//     GGX microfacet lobe; both directions refract into the layer (Snell) and
//     lose (1 - F) on the way in and out; radiance leaving the denser layer is
//     divided by ior^2 (f = T_i T_v f_in(wi', wv') / ior^2);
//   * a binder: Lambertian with albedo `binder_*` where no flake lies;
//   * a base coat of flakes: discs with log-normally distributed diameters
//     (`flake_size_um`, `flake_size_sigma`) covering `coverage` of the area,
//     normals tilted from N by a half-normal angle (`tilt_sigma_deg`), each a
//     narrow reflection lobe (`flake_roughness_deg`) of one of three types:
//       metallic      Schlick reflectance with colour `flake_*`;
//       interference  a thin film (`film_ior`, `film_thickness_nm`) on the
//                     flake: Airy reflectance per wavelength, colour shifting
//                     with angle;
//       diffractive   a grating (`grating_period_um`) along a random direction
//                     in the flake: orders m = +-1, +-2 leave at
//                     sin(theta_m) = sin(theta_i) + m lambda / period, split
//                     by wavelength into a rainbow.
// Flakes are found through a wrapping grid of cells (the tile repeats with no
// seam); where several overlap, the top one shows. A pixel of a sampled
// dataset integrates its footprint over a grid of sub-points
// `sample_spacing` flakes apart (half a flake; at most `pixel_samples` per
// edge, 4 by default), so several flakes can fall
// into one pixel. Wavelengths of R, G, B: 610, 550,
// 465 nm. Deterministic for a seed.
#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <map>
#include <sstream>

#include "core/shading.h"
#include "ecoat/coating_model.h"
#include "models/physical_model.h"

namespace ecoat {

namespace {

using shading::fresnel_dielectric;
using shading::ggx_d;
using shading::mix64;
using shading::smith_g1;

constexpr double kWavelengthNm[3] = {610.0, 550.0, 465.0};

double hash01(std::uint64_t seed, int a, int b, int c, int stream)
{
    std::uint64_t h = mix64(seed ^ mix64(std::uint64_t(std::uint32_t(a)) * 0x100000001B3ull ^
                                         (std::uint64_t(std::uint32_t(b)) << 21) ^ (std::uint64_t(c) << 42) ^
                                         (std::uint64_t(stream) << 56)));
    return double(h >> 11) * (1.0 / 9007199254740992.0);
}

double gaussian(std::uint64_t seed, int a, int b, int c, int stream)
{
    double u1 = std::max(hash01(seed, a, b, c, stream), 1e-12), u2 = hash01(seed, a, b, c, stream + 1);
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

// Unpolarised Fresnel reflectance from a medium of index n1 into n2.
// Narrow lobe over directions, normalised over the sphere for small widths.
double lobe(double angle, double sigma)
{
    return std::exp(-0.5 * angle * angle / (sigma * sigma)) / (2.0 * kPi * sigma * sigma);
}

double angle_between(Vec3 a, Vec3 b)
{
    return std::acos(std::clamp(dot(a, b), -1.0, 1.0));
}

// Thin-film reflectance (Airy) at normal-relative cosine cos_i inside a medium
// of index n0, film n1 of thickness d over a substrate n2, wavelength lambda.
double thin_film_reflectance(double cos_i, double n0, double n1, double n2, double d_nm, double lambda_nm)
{
    double sin_i = std::sqrt(std::max(0.0, 1.0 - cos_i * cos_i));
    double sin_1 = n0 / n1 * sin_i, cos_1 = std::sqrt(std::max(0.0, 1.0 - sin_1 * sin_1));
    double sin_2 = n0 / n2 * sin_i, cos_2 = std::sqrt(std::max(0.0, 1.0 - sin_2 * sin_2));
    double r01 = (n0 * cos_i - n1 * cos_1) / (n0 * cos_i + n1 * cos_1);
    double r12 = (n1 * cos_1 - n2 * cos_2) / (n1 * cos_1 + n2 * cos_2);
    double delta = 4.0 * kPi * n1 * d_nm * cos_1 / lambda_nm;
    std::complex<double> e = std::polar(1.0, delta);
    std::complex<double> r = (r01 + r12 * e) / (1.0 + r01 * r12 * e);
    return std::norm(r);
}

struct Flake {
    bool present = false;
    Vec3 normal{0, 0, 1};
    Vec3 grating{1, 0, 0};
    double brightness = 1.0;
};

class PhysicalModel final : public CoatingModel {
public:
    PhysicalModel(PhysicalParams p, std::uint64_t seed) : p_(std::move(p)), seed_(seed)
    {
        // Grid cells of at least the largest likely flake (mean + 3 sigma in log).
        double tile_um = p_.tile_mm * 1000.0;
        double big = p_.flake_size_um * std::exp(3.0 * p_.flake_size_sigma);
        cells_ = std::max(1, int(std::floor(tile_um / big)));
        cell_um_ = tile_um / cells_;
        // Flakes per cell: coverage times cell area over the mean flake area.
        double mean_area = kPi / 4.0 * p_.flake_size_um * p_.flake_size_um *
                           std::exp(2.0 * p_.flake_size_sigma * p_.flake_size_sigma);
        per_cell_ = p_.coverage * cell_um_ * cell_um_ / mean_area;
    }

    double tile_size_mm() const override { return p_.tile_mm; }

    Rgb brdf(double u, double v, Vec3 wi, Vec3 wv) const override
    {
        if (wi.z <= 0.0 || wv.z <= 0.0) return {};
        wi = normalize(wi);
        wv = normalize(wv);
        return shade(flake_at(u, v), wi, wv);
    }

    Rgb brdf_pixel(double u, double v, double pixel, Vec3 wi, Vec3 wv) const override
    {
        if (wi.z <= 0.0 || wv.z <= 0.0) return {};
        wi = normalize(wi);
        wv = normalize(wv);
        // Sub-points sample_spacing flakes apart, at most pixel_samples^2.
        double pixel_um = pixel * p_.tile_mm * 1000.0;
        int n = std::clamp(int(std::ceil(pixel_um / (p_.sample_spacing * p_.flake_size_um))), 1,
                           std::max(1, int(std::lround(p_.pixel_samples))));
        double acc[3] = {0, 0, 0};
        for (int j = 0; j < n; ++j)
            for (int i = 0; i < n; ++i) {
                Rgb c = shade(flake_at(u + pixel * ((i + 0.5) / n - 0.5), v + pixel * ((j + 0.5) / n - 0.5)),
                              wi, wv);
                acc[0] += c.r;
                acc[1] += c.g;
                acc[2] += c.b;
            }
        double k = 1.0 / (n * n);
        return {float(acc[0] * k), float(acc[1] * k), float(acc[2] * k)};
    }

private:
    Rgb shade(const Flake& f, Vec3 wi, Vec3 wv) const
    {
        const double ior = p_.coat_ior;
        Vec3 h = normalize(wi + wv);
        double coat = fresnel_dielectric(dot(wi, h), ior) * ggx_d(h.z, p_.coat_alpha) *
                      smith_g1(wi.z, p_.coat_alpha) * smith_g1(wv.z, p_.coat_alpha) / (4.0 * wi.z * wv.z);
        double transmit = (1.0 - fresnel_dielectric(wi.z, ior)) * (1.0 - fresnel_dielectric(wv.z, ior));
        Vec3 ti = refract_into(wi, ior), tv = refract_into(wv, ior);
        double under[3];
        if (!f.present) {
            for (int c = 0; c < 3; ++c) under[c] = p_.binder[c] / kPi;
        } else {
            flake_brdf(f, ti, tv, under);
        }
        double scale = transmit / (ior * ior);
        return {float(coat + scale * under[0]), float(coat + scale * under[1]),
                float(coat + scale * under[2])};
    }

    // BRDF of one flake inside the layer, for refracted directions ti, tv.
    void flake_brdf(const Flake& f, Vec3 ti, Vec3 tv, double out[3]) const
    {
        const double sigma = p_.flake_roughness_deg * kDegToRad;
        double cos_i = dot(ti, f.normal), cos_v = dot(tv, f.normal);
        for (int c = 0; c < 3; ++c) out[c] = p_.flake_diffuse * p_.binder[c] / kPi;
        if (cos_i <= 0.0 || cos_v <= 0.0) return;
        Vec3 h = normalize(ti + tv);
        double cos_d = dot(ti, h);
        if (p_.type == FlakeType::diffractive) {
            // Grating equation on the flake: the tangential component of the
            // outgoing direction is that of the mirror direction shifted by
            // m lambda / period along the grating (lambda in the binder).
            Vec3 n = f.normal;
            Vec3 g = normalize(f.grating - dot(f.grating, n) * n);
            Vec3 mirror = 2.0 * cos_i * n - ti;
            Vec3 mirror_t = mirror - dot(mirror, n) * n;
            for (int c = 0; c < 3; ++c) {
                double lambda_um = kWavelengthNm[c] / 1000.0 / p_.coat_ior;
                double sum = p_.order_efficiency[0] * lobe(angle_between(tv, mirror), sigma);
                for (int m = -2; m <= 2; ++m) {
                    if (m == 0) continue;
                    Vec3 t = mirror_t + (m * lambda_um / p_.grating_period_um) * g;
                    double t2 = dot(t, t);
                    if (t2 >= 1.0) continue;
                    Vec3 dir = t + std::sqrt(1.0 - t2) * n;
                    sum += p_.order_efficiency[std::abs(m)] * lobe(angle_between(tv, dir), sigma);
                }
                out[c] += f.brightness * p_.flake[c] * sum / std::max(cos_v, 0.05);
            }
            return;
        }
        // Mirror-like flake: a lobe of half vectors about its normal (the
        // Jacobian from directions to half vectors is 1 / (4 cos_d)).
        double d = lobe(angle_between(h, f.normal), sigma) / (4.0 * cos_i * cos_v) * dot(h, f.normal);
        for (int c = 0; c < 3; ++c) {
            double reflectance;
            if (p_.type == FlakeType::interference)
                reflectance = thin_film_reflectance(cos_d, p_.coat_ior, p_.film_ior, p_.substrate_ior,
                                                    p_.film_thickness_nm, kWavelengthNm[c]) *
                              p_.flake[c];
            else {
                double m = 1.0 - cos_d, m5 = m * m * m * m * m;
                reflectance = p_.flake[c] + (1.0 - p_.flake[c]) * m5;
            }
            out[c] += f.brightness * reflectance * d;
        }
    }

    // The top flake covering tile position (u, v), if any.
    Flake flake_at(double u, double v) const
    {
        double x = (u - std::floor(u)) * cells_, y = (v - std::floor(v)) * cells_;
        int cx = int(std::floor(x)), cy = int(std::floor(y));
        Flake best;
        double best_depth = -1.0;
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                int gx = cx + dx, gy = cy + dy;
                int wx = ((gx % cells_) + cells_) % cells_, wy = ((gy % cells_) + cells_) % cells_;
                // Poisson-like count: floor or ceil of the mean, by the cell's hash.
                double mean = per_cell_;
                int count = int(mean) + (hash01(seed_, wx, wy, 0, 0) < mean - std::floor(mean) ? 1 : 0);
                for (int k = 1; k <= count; ++k) {
                    double px = gx + hash01(seed_, wx, wy, k, 1), py = gy + hash01(seed_, wx, wy, k, 2);
                    double diameter_um =
                        p_.flake_size_um * std::exp(p_.flake_size_sigma * gaussian(seed_, wx, wy, k, 3));
                    double r = 0.5 * diameter_um / cell_um_;
                    double ddx = x - px, ddy = y - py;
                    if (ddx * ddx + ddy * ddy > r * r) continue;
                    double depth = hash01(seed_, wx, wy, k, 5);
                    if (depth <= best_depth) continue;
                    best_depth = depth;
                    double tilt = std::fabs(gaussian(seed_, wx, wy, k, 6)) * p_.tilt_sigma_deg * kDegToRad;
                    double azimuth = 2.0 * kPi * hash01(seed_, wx, wy, k, 8);
                    best.present = true;
                    best.normal = spherical_direction(std::min(tilt, 80.0 * kDegToRad), azimuth);
                    double g = 2.0 * kPi * hash01(seed_, wx, wy, k, 9);
                    best.grating = {std::cos(g), std::sin(g), 0.0};
                    best.brightness = 1.0 - p_.brightness_spread * hash01(seed_, wx, wy, k, 10);
                }
            }
        return best;
    }

    PhysicalParams p_;
    std::uint64_t seed_;
    int cells_ = 1;
    double cell_um_ = 1.0, per_cell_ = 1.0;
};

}  // namespace

std::shared_ptr<const CoatingModel> make_physical_model(const PhysicalParams& params, std::uint64_t seed)
{
    return std::make_shared<PhysicalModel>(params, seed);
}

bool physical_preset(const std::string& name, PhysicalParams& p)
{
    p = PhysicalParams{};
    if (name == "vmp") {
        // Vacuum-metallised: thin, flat, well aligned mirror flakes, densely packed.
        p.flake_size_um = 12.0;
        p.coverage = 0.95;
        p.tilt_sigma_deg = 2.5;
        p.flake_roughness_deg = 1.0;
        p.flake = {0.95, 0.95, 0.96};
        p.brightness_spread = 0.1;
        p.flake_diffuse = 0.02;
        return true;
    }
    if (name == "silverdollar") {
        // Aluminium "silver dollar" flakes, 18 um, moderately aligned.
        p.flake_size_um = 18.0;
        p.coverage = 0.55;
        p.tilt_sigma_deg = 10.0;
        p.flake_roughness_deg = 0.8;
        return true;
    }
    if (name == "utp") {
        // Ultra-thin coloured aluminium, 21 um, sparse and widely tilted: high
        // sparkle contrast over a dark binder.
        p.flake_size_um = 21.0;
        p.coverage = 0.35;
        p.tilt_sigma_deg = 14.0;
        p.flake_roughness_deg = 0.75;
        p.flake = {0.85, 0.62, 0.3};
        p.binder = {0.02, 0.015, 0.01};
        return true;
    }
    if (name == "polychromatic") {
        // Holographic flakes of 150 um: diffraction gratings splitting light
        // into a rainbow of two orders; large flakes, smoother peaks.
        p.type = FlakeType::diffractive;
        p.flake_size_um = 150.0;
        p.flake_size_sigma = 0.2;
        p.coverage = 0.6;
        p.tilt_sigma_deg = 6.0;
        p.flake_roughness_deg = 2.4;
        p.flake = {0.9, 0.9, 0.9};
        p.brightness_spread = 0.2;
        p.binder = {0.03, 0.03, 0.035};
        return true;
    }
    if (name == "pearl") {
        // Interference (pearlescent) flakes: a TiO2 film on mica.
        p.type = FlakeType::interference;
        p.flake_size_um = 15.0;
        p.coverage = 0.7;
        p.tilt_sigma_deg = 8.0;
        p.flake_roughness_deg = 2.0;
        p.flake = {1.0, 1.0, 1.0};
        p.flake_diffuse = 0.05;
        return true;
    }
    return false;
}

namespace {

struct NumberParam {
    const char* key;
    double PhysicalParams::*field;
    double min, max;
};
constexpr NumberParam kNumbers[] = {
    {"coat_ior", &PhysicalParams::coat_ior, 1.0, 3.0},
    {"coat_roughness", &PhysicalParams::coat_alpha, 0.001, 1.0},
    {"flake_size_um", &PhysicalParams::flake_size_um, 0.5, 2000.0},
    {"flake_size_sigma", &PhysicalParams::flake_size_sigma, 0.0, 1.0},
    {"coverage", &PhysicalParams::coverage, 0.0, 1.0},
    {"tilt_sigma_deg", &PhysicalParams::tilt_sigma_deg, 0.0, 45.0},
    {"flake_roughness_deg", &PhysicalParams::flake_roughness_deg, 0.05, 30.0},
    {"flake_diffuse", &PhysicalParams::flake_diffuse, 0.0, 1.0},
    {"brightness_spread", &PhysicalParams::brightness_spread, 0.0, 1.0},
    {"film_ior", &PhysicalParams::film_ior, 1.0, 4.0},
    {"substrate_ior", &PhysicalParams::substrate_ior, 1.0, 4.0},
    {"film_thickness_nm", &PhysicalParams::film_thickness_nm, 1.0, 2000.0},
    {"grating_period_um", &PhysicalParams::grating_period_um, 0.3, 20.0},
    {"tile_mm", &PhysicalParams::tile_mm, 0.01, 1000.0},
    {"pixel_samples", &PhysicalParams::pixel_samples, 1.0, 64.0},
    {"sample_spacing", &PhysicalParams::sample_spacing, 0.05, 4.0},
};
struct ColourParam {
    const char* key;
    std::array<double, 3> PhysicalParams::*field;
};
constexpr ColourParam kColours[] = {
    {"binder", &PhysicalParams::binder},
    {"flake", &PhysicalParams::flake},
    {"order_efficiency", &PhysicalParams::order_efficiency},
};

std::string allowed_keys()
{
    std::string s = "type";
    for (const auto& n : kNumbers) s += std::string(", ") + n.key;
    for (const auto& c : kColours) s += std::string(", ") + c.key;
    return s;
}

}  // namespace

Status set_physical_param(PhysicalParams& p, const std::string& key, const std::string& value)
{
    auto bad = [&](const std::string& why) {
        return Status::failure("model parameter " + key + "=" + value + ": " + why);
    };
    if (key == "type") {
        if (value == "metallic")
            p.type = FlakeType::metallic;
        else if (value == "interference")
            p.type = FlakeType::interference;
        else if (value == "diffractive")
            p.type = FlakeType::diffractive;
        else
            return bad("allowed: metallic, interference, diffractive");
        return {};
    }
    for (const auto& n : kNumbers) {
        if (key != n.key) continue;
        std::istringstream in(value);
        double v;
        std::string rest;
        if (!(in >> v) || (in >> rest)) return bad("not a number");
        if (!(v >= n.min && v <= n.max))
            return bad("must lie in [" + std::to_string(n.min) + ", " + std::to_string(n.max) + "]");
        p.*n.field = v;
        return {};
    }
    for (const auto& c : kColours) {
        if (key != c.key) continue;
        std::array<double, 3> v{};
        char c1 = 0, c2 = 0;
        std::istringstream in(value);
        std::string rest;
        if (!(in >> v[0] >> c1 >> v[1] >> c2 >> v[2]) || c1 != ',' || c2 != ',' || (in >> rest))
            return bad("expected three numbers R,G,B");
        for (double x : v)
            if (!(x >= 0.0 && x <= 1.0)) return bad("each value must lie in [0, 1]");
        p.*c.field = v;
        return {};
    }
    return Status::failure("unknown model parameter '" + key + "' (allowed: " + allowed_keys() + ")");
}

}  // namespace ecoat
