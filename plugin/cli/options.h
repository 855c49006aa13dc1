// options.h — option groups that several subcommands share: each adds its
// options to a subcommand and turns what was given into library options.
#pragma once

#include <CLI/CLI.hpp>
#include <array>
#include <optional>

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "ecoat/coating_model.h"
#include "ecoat/lookup.h"
#include "ecoat/plan.h"
#include "ecoat/result.h"

namespace ecoat::cli {

/// Three finite numbers written X,Y,Z; nothing else.
std::optional<std::array<double, 3>> parse_triple(const std::string& text);

/// The sampling plan: representation and steps (the paper's where not given).
struct PlanArgs {
    std::string representation;  ///< empty: the caller's fallback
    std::optional<double> step_theta_h, step_theta_d, step_phi_d, step_phi_h;
    double max_elevation = 75.0, azimuth_separation = 0.0, phi_d = 90.0, refraction_ior = 0.0;

    /// `what` follows the representation's help (e.g. its default).
    void add_to(CLI::App* cmd, bool representation_required, const std::string& what = "");
    /// The plan options, `fallback` the representation when none was given;
    /// fails naming the option at fault.
    Result<PlanOptions> options(std::string_view fallback = "bivariate-isotropic") const;
};

/// The BTF specular fix, shared by lookup and pack.
struct SpecularArgs {
    std::string fix = "auto", color;
    std::optional<double> k, alpha;

    void add_to(CLI::App* cmd);
    Result<LookupOptions> options() const;
};

/// Overrides of a preset's parameters, shared by synth, lookup and lifetime.
struct ModelArgs {
    std::vector<std::string> pairs;
    std::string file;

    void add_to(CLI::App* cmd);
    bool given() const { return !pairs.empty() || !file.empty(); }
    Result<ModelParameters> parameters() const;
};

/// A camera's pixel pitch, as DPI or micrometres.
struct PitchArgs {
    double dpi = 0.0, pixel_um = 0.0;

    void add_to(CLI::App* cmd, const std::string& what);
    /// The pitch in millimetres, if either option was given.
    std::optional<double> pitch_mm() const;
};

/// "A,B" as two finite numbers; the message names `option`.
Result<std::pair<double, double>> parse_pair(const std::string& text, const std::string& option);

/// "THETA,PHI" as a direction's two angles in degrees: THETA in 0..180, PHI in
/// -360..360; the message names `option`.
Result<std::pair<double, double>> parse_direction(const std::string& text, const std::string& option);

/// `--seed`, an unsigned integer (a negative one refused, not wrapped round).
CLI::Option* add_seed_option(CLI::App* cmd, std::uint64_t& seed, const std::string& help);

/// Whether THETA, PHI (degrees) is a direction lookup takes (THETA in 0..180,
/// PHI in -360..360), for the options and the queries on standard input alike.
bool direction_in_range(double theta, double phi);
inline constexpr const char* kDirectionRange = "a direction is THETA in 0..180 and PHI in -360..360 degrees";

/// A number above zero, or zero and above: CLI11's PositiveNumber and
/// NonNegativeNumber, whose messages print the largest double in full (309
/// digits).
const CLI::Validator& positive_number();
const CLI::Validator& non_negative_number();

}  // namespace ecoat::cli
