#include "options.h"

#include <cmath>
#include <cstdlib>
#include <sstream>

namespace ecoat::cli {

namespace {
constexpr double kMaxSpecular = 1e6;  // the specular fix's largest k, alpha and colour
}

std::optional<std::array<double, 3>> parse_triple(const std::string& text)
{
    std::array<double, 3> v{};
    char c1 = 0, c2 = 0;
    std::istringstream in(text);
    if (!(in >> v[0] >> c1 >> v[1] >> c2 >> v[2]) || c1 != ',' || c2 != ',' || !(in >> std::ws).eof())
        return std::nullopt;
    for (double x : v)
        if (!std::isfinite(x)) return std::nullopt;
    return v;
}

void PlanArgs::add_to(CLI::App* cmd, bool representation_required, const std::string& what)
{
    auto* r =
        cmd->add_option("--representation", representation,
                        "btf, isotropic, bivariate-isotropic, anisotropic, bivariate-anisotropic" + what);
    if (representation_required) r->required();
    cmd->add_option("--step-theta-h", step_theta_h, "theta_h step, degrees (paper: 5)");
    cmd->add_option("--step-theta-d", step_theta_d, "theta_d step, degrees (paper: 15; isotropic 5)");
    cmd->add_option("--step-phi-d", step_phi_d, "phi_d step, degrees (paper: 5)");
    cmd->add_option("--step-phi-h", step_phi_h, "phi_h step, degrees (paper: 15)");
    cmd->add_option("--max-elevation", max_elevation, "device's maximum elevation, degrees (paper: 75)");
    cmd->add_option("--phi-d", phi_d,
                    "phi_d the bivariate isotropic and anisotropic grids fix, degrees (paper: 90)");
    cmd->add_option("--refraction-ior", refraction_ior,
                    "put the grid inside a clear coat of this index (0: off, the paper's layout)");
    cmd->add_option("--azimuth-separation", azimuth_separation,
                    "bivariate anisotropic: azimuth between light and camera, degrees (0: coaxial)");
}

Result<PlanOptions> PlanArgs::options(std::string_view fallback) const
{
    auto rep = parse_representation(representation.empty() ? fallback : std::string_view(representation));
    if (!rep) return Result<PlanOptions>::invalid("option --representation: " + rep.error());
    PlanOptions o = PlanOptions::paper_defaults(*rep);
    // Given steps go to the plan as they are: a negative or zero one is refused
    // there, never replaced by the default.
    o.step_theta_h = step_theta_h.value_or(o.step_theta_h);
    o.step_theta_d = step_theta_d.value_or(o.step_theta_d);
    o.step_phi_d = step_phi_d.value_or(o.step_phi_d);
    o.step_phi_h = step_phi_h.value_or(o.step_phi_h);
    o.max_elevation = max_elevation;
    o.azimuth_separation = azimuth_separation;
    o.phi_d = phi_d;
    o.refraction_ior = refraction_ior;
    return o;
}

void SpecularArgs::add_to(CLI::App* cmd)
{
    cmd->add_option("--specular-fix", fix, "BTF: auto (as the file says), on, off")
        ->check(CLI::IsMember({"auto", "on", "off"}));
    // Bounded above so that the lobe (k x c_s x cos^alpha) stays a finite number.
    cmd->add_option("--specular-k", k, "BTF: override the lobe's attenuation k")
        ->check(CLI::Range(0.0, kMaxSpecular));
    cmd->add_option("--specular-color", color, "BTF: override the lobe's colour c_s as R,G,B");
    cmd->add_option("--specular-alpha", alpha, "BTF: override the lobe's shininess alpha")
        ->check(CLI::Range(1e-6, kMaxSpecular));
}

Result<LookupOptions> SpecularArgs::options() const
{
    using R = Result<LookupOptions>;
    LookupOptions o;
    o.specular_fix = fix == "on"    ? LookupOptions::SpecularFix::on
                     : fix == "off" ? LookupOptions::SpecularFix::off
                                    : LookupOptions::SpecularFix::automatic;
    o.specular_k = k;
    o.specular_alpha = alpha;
    if (!color.empty()) {
        auto c = parse_triple(color);
        if (!c || (*c)[0] < 0 || (*c)[1] < 0 || (*c)[2] < 0 || (*c)[0] > kMaxSpecular ||
            (*c)[1] > kMaxSpecular || (*c)[2] > kMaxSpecular)
            return R::invalid("option --specular-color: expected R,G,B in 0..1e6, got '" + color + "'");
        o.specular_color = Rgb{float((*c)[0]), float((*c)[1]), float((*c)[2])};
    }
    return o;
}

void ModelArgs::add_to(CLI::App* cmd)
{
    cmd->add_option("--param", pairs, "override a preset parameter, KEY=VALUE (repeatable)");
    cmd->add_option("--params", file, "override preset parameters from a JSON object file");
}

Result<ModelParameters> ModelArgs::parameters() const
{
    using R = Result<ModelParameters>;
    ModelParameters out;
    if (!file.empty()) {
        auto read = read_model_parameters(file);
        if (!read) return R::invalid(read.error());
        out = *read;
    }
    for (const auto& kv : pairs) {
        auto eq = kv.find('=');
        if (eq == std::string::npos || eq == 0)
            return R::invalid("option --param: expected KEY=VALUE, got '" + kv + "'");
        out[kv.substr(0, eq)] = kv.substr(eq + 1);
    }
    return out;
}

void PitchArgs::add_to(CLI::App* cmd, const std::string& what)
{
    auto* d =
        cmd->add_option("--dpi", dpi, "pixel pitch as dots per inch" + what)->check(CLI::Range(1.0, 1e6));
    cmd->add_option("--pixel-um", pixel_um, "pixel pitch in micrometres" + what)
        ->check(CLI::Range(0.01, 1e5))
        ->excludes(d);
}

std::optional<double> PitchArgs::pitch_mm() const
{
    if (pixel_um > 0.0) return pixel_um / 1000.0;
    if (dpi > 0.0) return 25.4 / dpi;
    return std::nullopt;
}

Result<std::pair<double, double>> parse_pair(const std::string& text, const std::string& option)
{
    using R = Result<std::pair<double, double>>;
    double a = 0, b = 0;
    char comma = 0, extra = 0;
    std::istringstream in(text);
    if (!(in >> a >> comma >> b) || comma != ',' || (in >> extra))
        return R::invalid("option " + option + ": expected two numbers 'A,B', got '" + text + "'");
    if (!std::isfinite(a) || !std::isfinite(b))
        return R::invalid("option " + option + ": values must be finite");
    return std::make_pair(a, b);
}

CLI::Option* add_seed_option(CLI::App* cmd, std::uint64_t& seed, const std::string& help)
{
    return cmd->add_option("--seed", seed, help)->check(non_negative_number());
}

bool direction_in_range(double theta, double phi)
{
    return theta >= 0.0 && theta <= 180.0 && std::abs(phi) <= 360.0;
}

Result<std::pair<double, double>> parse_direction(const std::string& text, const std::string& option)
{
    using R = Result<std::pair<double, double>>;
    auto d = parse_pair(text, option);
    if (!d) return d;
    if (!direction_in_range(d->first, d->second))
        return R::invalid("option " + option + ": " + kDirectionRange + ", got '" + text + "'");
    return d;
}

namespace {

CLI::Validator number_at_least_zero(bool zero_too)
{
    return CLI::Validator(
        [zero_too](std::string& value) -> std::string {
            char* end = nullptr;
            const double x = std::strtod(value.c_str(), &end);
            if (end && *end == '\0' && !value.empty() && (x > 0.0 || (zero_too && x == 0.0))) return {};
            return "'" + value + "' must be a number " + (zero_too ? "0 or above" : "above 0");
        },
        zero_too ? "NONNEGATIVE" : "POSITIVE");
}

}  // namespace

const CLI::Validator& positive_number()
{
    static const CLI::Validator v = number_at_least_zero(false);
    return v;
}

const CLI::Validator& non_negative_number()
{
    static const CLI::Validator v = number_at_least_zero(true);
    return v;
}

}  // namespace ecoat::cli
