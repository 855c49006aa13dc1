// Procedural coatings. The metallic preset is a first physically motivated
// model: a clear coat (GGX reflection with Schlick's Fresnel, transmission
// losses on the way in and out) over a binder holding one layer of mirror-like
// metallic flakes. Flakes are the cells of a wrapping Worley pattern, each with
// its own normal, tilted from the surface normal by a half-normal angle, and
// its own reflectance. Each flake reflects in a narrow lobe about its normal.
#include "ecoat/coating_model.h"

#include "ecoat/atomic_file.h"
#include "ecoat/text.h"

#include "core/shading.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "models/physical_model.h"

namespace ecoat {

namespace {

using shading::ggx_d;
using shading::mix64;
using shading::smith_g1;

double unit_random(std::uint64_t seed, int ix, int iy, int stream)
{
    std::uint64_t h = mix64(seed ^ mix64((std::uint64_t(std::uint32_t(ix)) << 32) ^ std::uint32_t(iy) ^
                                         (std::uint64_t(stream) << 56)));
    return double(h >> 11) * (1.0 / 9007199254740992.0);
}

double schlick_fresnel(double cos_theta, double f0)
{
    double m = std::clamp(1.0 - cos_theta, 0.0, 1.0);
    double m2 = m * m;
    return f0 + (1.0 - f0) * m2 * m2 * m;
}

class LambertModel final : public CoatingModel {
public:
    Rgb brdf(double, double, Vec3 wi, Vec3 wv) const override
    {
        if (wi.z <= 0.0 || wv.z <= 0.0) return {};
        const float f = static_cast<float>(1.0 / kPi);
        return {f, f, f};
    }
    double tile_size_mm() const override { return 5.0; }
};

// Cycles' Glossy BSDF with GGX distribution, exactly (the calibration preset
// `ggx`): f = c D G2 / (4 cos theta_i cos theta_o), alpha = roughness^2,
// D = alpha^2 / (pi (1 + (alpha^2 - 1) cos^2 theta_h)^2), height-correlated
// Smith G2 = 1 / (1 + Lambda_i + Lambda_o) with
// Lambda = (sqrt(1 + alpha^2 tan^2 theta) - 1) / 2, no Fresnel.
struct GgxParams {
    double roughness = 0.5;
    Rgb color = {1.f, 1.f, 1.f};
};

class GgxModel final : public CoatingModel {
public:
    explicit GgxModel(const GgxParams& p) : p_(p) {}
    Rgb brdf(double, double, Vec3 wi, Vec3 wv) const override
    {
        // alpha = 0 is a mirror: no finite BRDF a dataset could sample.
        const double f = shading::cycles_ggx_reflection(p_.roughness * p_.roughness, wi, wv);
        return {float(p_.color.r * f), float(p_.color.g * f), float(p_.color.b * f)};
    }
    double tile_size_mm() const override { return 5.0; }

private:
    GgxParams p_;
};

Status set_ggx_param(GgxParams& p, const std::string& key, const std::string& value)
{
    auto bad = [&](const std::string& why) {
        return Status::invalid("model parameter " + key + "=" + value + ": " + why);
    };
    std::istringstream in(value);
    std::string rest;
    if (key == "roughness") {
        double v;
        if (!(in >> v) || (in >> rest)) return bad("not a number");
        if (!(v > 0.0 && v <= 1.0))
            return bad("must lie in (0, 1] (0 is a mirror, which no dataset can sample)");
        p.roughness = v;
        return {};
    }
    if (key == "color") {
        double r, g, b;
        char c1 = 0, c2 = 0;
        if (!(in >> r >> c1 >> g >> c2 >> b) || c1 != ',' || c2 != ',' || (in >> rest))
            return bad("expected three numbers R,G,B");
        for (double x : {r, g, b})
            if (!(x >= 0.0 && std::isfinite(x))) return bad("each value must be finite and >= 0");
        p.color = {float(r), float(g), float(b)};
        return {};
    }
    return Status::invalid("unknown model parameter '" + key + "' of preset ggx (allowed: roughness, color)");
}

struct MetallicParams {
    double coat_f0 = 0.04;                 // clear coat, n = 1.5
    double coat_alpha = 0.05;              // clear coat roughness (GGX)
    Rgb binder = {0.03f, 0.035f, 0.045f};  // diffuse albedo between flakes
    int flakes_per_side = 24;              // Worley cells along one tile edge
    double coverage = 0.75;                // fraction of cells holding a flake
    double tilt_sigma_deg = 12.0;          // spread of flake normals about N
    double lobe_sigma_deg = 1.5;           // angular width of a flake's reflection
    Rgb flake = {0.85f, 0.86f, 0.9f};      // flake reflectance (aluminium)
    double tile_mm = 5.0;
};

class MetallicModel final : public CoatingModel {
public:
    MetallicModel(MetallicParams p, std::uint64_t seed) : p_(p), seed_(seed) {}

    Rgb brdf(double u, double v, Vec3 wi, Vec3 wv) const override
    {
        if (wi.z <= 0.0 || wv.z <= 0.0) return {};
        wi = normalize(wi);
        wv = normalize(wv);
        Vec3 h = normalize(wi + wv);
        double cos_d = dot(wi, h);
        double coat = schlick_fresnel(cos_d, p_.coat_f0) * ggx_d(h.z, p_.coat_alpha) *
                      smith_g1(wi.z, p_.coat_alpha) * smith_g1(wv.z, p_.coat_alpha) / (4.0 * wi.z * wv.z);
        double transmit =
            (1.0 - schlick_fresnel(wi.z, p_.coat_f0)) * (1.0 - schlick_fresnel(wv.z, p_.coat_f0));

        Flake f = flake_at(u, v);
        Rgb base = p_.binder;
        double scale = 1.0 / kPi;
        Rgb out;
        if (f.present) {
            // Narrow lobe about the flake normal, normalised over the sphere
            // of half vectors (small-angle Gaussian), as a microfacet BRDF.
            double cos_f = std::clamp(dot(h, f.normal), -1.0, 1.0);
            double delta = std::acos(cos_f);
            double sigma = p_.lobe_sigma_deg * kDegToRad;
            double lobe = std::exp(-0.5 * delta * delta / (sigma * sigma)) / (2.0 * kPi * sigma * sigma);
            double glint = f.brightness * lobe * std::max(cos_f, 0.0) / (4.0 * wi.z * wv.z);
            double metal_f = schlick_fresnel(cos_d, 0.0);  // metal's grazing brightening
            double g = glint * (1.0 + metal_f);
            out = {float(transmit * (g * p_.flake.r + 0.1 * p_.flake.r * scale)),
                   float(transmit * (g * p_.flake.g + 0.1 * p_.flake.g * scale)),
                   float(transmit * (g * p_.flake.b + 0.1 * p_.flake.b * scale))};
        } else {
            out = {float(transmit * base.r * scale), float(transmit * base.g * scale),
                   float(transmit * base.b * scale)};
        }
        out.r += float(coat);
        out.g += float(coat);
        out.b += float(coat);
        return out;
    }
    double tile_size_mm() const override { return p_.tile_mm; }

private:
    struct Flake {
        bool present = false;
        Vec3 normal;
        double brightness = 1.0;
    };

    // The nearest jittered feature point, over the 3 x 3 neighbouring cells,
    // with the tile wrapping so that the tiled coating has no seams.
    Flake flake_at(double u, double v) const
    {
        const int n = p_.flakes_per_side;
        double x = (u - std::floor(u)) * n, y = (v - std::floor(v)) * n;
        int cx = static_cast<int>(std::floor(x)), cy = static_cast<int>(std::floor(y));
        double best = 1e30;
        int bx = 0, by = 0;
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                int gx = cx + dx, gy = cy + dy;
                int wx = ((gx % n) + n) % n, wy = ((gy % n) + n) % n;
                double px = gx + unit_random(seed_, wx, wy, 0);
                double py = gy + unit_random(seed_, wx, wy, 1);
                double d2 = (px - x) * (px - x) + (py - y) * (py - y);
                if (d2 < best) {
                    best = d2;
                    bx = wx;
                    by = wy;
                }
            }
        Flake f;
        f.present = unit_random(seed_, bx, by, 2) < p_.coverage;
        // Tilt: half-normal angle (Box-Muller), azimuth uniform.
        double r1 = std::max(unit_random(seed_, bx, by, 3), 1e-12), r2 = unit_random(seed_, bx, by, 4);
        double tilt = std::fabs(std::sqrt(-2.0 * std::log(r1)) * std::cos(2.0 * kPi * r2)) *
                      p_.tilt_sigma_deg * kDegToRad;
        double azimuth = 2.0 * kPi * unit_random(seed_, bx, by, 5);
        f.normal = spherical_direction(std::min(tilt, 80.0 * kDegToRad), azimuth);
        f.brightness = 0.6 + 0.4 * unit_random(seed_, bx, by, 6);
        return f;
    }

    MetallicParams p_;
    std::uint64_t seed_;
};

}  // namespace

std::optional<std::string> synth_preset(std::string_view spec)
{
    if (!spec.starts_with(kSynthPrefix)) return std::nullopt;
    return std::string(spec.substr(kSynthPrefix.size()));
}

std::vector<std::string> coating_preset_names()
{
    return {"lambert", "ggx", "metallic", "vmp", "silverdollar", "utp", "polychromatic", "pearl"};
}

Result<ModelParameters> read_model_parameters(const std::string& path)
{
    using R = Result<ModelParameters>;
    if (std::string why = input_file_problem(path); !why.empty())
        return R::failure("model parameters '" + path + "': " + why);
    std::ifstream f(path);
    if (!f) return R::failure("model parameters '" + path + "': file not found or unreadable");
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(f);
    } catch (const nlohmann::json::exception& e) {
        return R::failure("model parameters '" + path + "': not valid JSON: " + error_text(e));
    }
    if (!j.is_object()) return R::failure("model parameters '" + path + "': expected a JSON object");
    ModelParameters out;
    for (const auto& [key, value] : j.items()) {
        std::ostringstream text;
        if (value.is_number()) {
            text << value.get<double>();
        } else if (value.is_string()) {
            text << value.get<std::string>();
        } else if (value.is_array() && value.size() == 3 && value[0].is_number() && value[1].is_number() &&
                   value[2].is_number()) {
            text << value[0].get<double>() << "," << value[1].get<double>() << "," << value[2].get<double>();
        } else {
            return R::failure("model parameters '" + path + "': '" + key +
                              "' must be a number, a string or three numbers");
        }
        out[key] = text.str();
    }
    return out;
}

Result<std::shared_ptr<const CoatingModel>> make_coating_model(std::string_view preset, std::uint64_t seed,
                                                               const ModelParameters& overrides)
{
    using R = Result<std::shared_ptr<const CoatingModel>>;
    std::string name(preset);
    PhysicalParams params;
    if (physical_preset(name, params)) {
        for (const auto& [key, value] : overrides)
            if (Status st = set_physical_param(params, key, value); !st) return R::failure(st.error());
        return R(make_physical_model(params, seed));
    }
    if (name == "ggx") {
        GgxParams p;
        for (const auto& [key, value] : overrides)
            if (Status st = set_ggx_param(p, key, value); !st) return R::failure(st.error());
        return R(std::make_shared<GgxModel>(p));
    }
    if (!overrides.empty() && (name == "lambert" || name == "metallic"))
        return R::failure("preset '" + name +
                          "' takes no parameters (the physical presets do: vmp, silverdollar, "
                          "utp, polychromatic, pearl)");
    if (name == "lambert") return R(std::make_shared<LambertModel>());
    if (name == "metallic") return R(std::make_shared<MetallicModel>(MetallicParams{}, seed));
    std::string allowed;
    for (const auto& n : coating_preset_names()) allowed += (allowed.empty() ? "" : ", ") + n;
    return R::failure("unknown coating preset '" + name + "' (allowed: " + allowed + ")");
}

}  // namespace ecoat
