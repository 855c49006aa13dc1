// ecoat/plan.h — the five representations and their sampling plans.
//
// A sampling plan is also a capture recipe: every sample names the light and
// camera directions (theta_i, phi_i, theta_v, phi_v) a gonioreflectometer must
// reach, and its half-difference angles. All angles here are in degrees, in
// the local frame of angles.h. The counts reproduce docs/design.md.
#pragma once

#include <cmath>
#include <string>
#include <string_view>
#include <vector>

#include "ecoat/contract.h"
#include "ecoat/result.h"

namespace ecoat {

enum class Representation { btf, isotropic, bivariate_isotropic, anisotropic, bivariate_anisotropic };

/// "btf", "isotropic", "bivariate-isotropic", "anisotropic", "bivariate-anisotropic".
std::string_view representation_name(Representation r);
/// Decodes a name (dashes or underscores); fails with the allowed set.
Result<Representation> parse_representation(std::string_view name);
bool is_half_difference(Representation r);

struct PlanOptions {
    Representation representation = Representation::bivariate_isotropic;
    double step_theta_h = 5.0;    ///< sets n = 90 / step samples along theta_h
    double step_theta_d = 15.0;   ///< uniform step along theta_d
    double step_phi_d = 5.0;      ///< uniform step over the folded [0, 90]
    double step_phi_h = 15.0;     ///< uniform step over [0, 360)
    double max_elevation = 75.0;  ///< the device's limit, bound included
    /// The phi_d that bivariate isotropic and the anisotropic grids fix
    /// (the paper: 90, the characteristic slice).
    double phi_d = 90.0;
    /// Half-difference grids: > 1 puts the grid inside a clear coat of this
    /// index (the paper's future work): each sample's angles are those of the
    /// directions refracted into the coat, its light and camera directions
    /// those outside; lookups refract the query the same way. 0: off.
    double refraction_ior = 0.0;
    /// Bivariate anisotropic only: azimuth between light and camera, which
    /// share one elevation (0 = coaxial, the paper's layout).
    double azimuth_separation = 0.0;

    /// The paper's steps for a representation.
    static PlanOptions paper_defaults(Representation r);
};

/// How the samples lie along one axis of the half-difference grid.
/// The values are the shader's (osl/ecoat_contract.h, ECOAT_AXIS_*): the pack
/// writes them as they are.
enum class AxisKind {
    fixed = ECOAT_AXIS_FIXED,  ///< one sample at `fixed_value`
    square_root =
        ECOAT_AXIS_SQUARE_ROOT,      ///< theta_k = 90 (k / n)^2, k = 0 .. n-1 (dense near the highlight)
    uniform = ECOAT_AXIS_UNIFORM,    ///< theta_k = k step, k = 0 .. count-1
    periodic = ECOAT_AXIS_PERIODIC,  ///< phi_k = k step over [0, 360), neighbours wrap
};

struct Axis {
    AxisKind kind = AxisKind::fixed;
    int count = 1;
    double step = 0.0;         ///< degrees (for square_root: 90 / n)
    double fixed_value = 0.0;  ///< degrees, for `fixed`

    double value(int k) const;
    /// Continuous sample index of an angle; the caller clamps or wraps.
    /// Inline: every lookup calls it for each axis.
    double continuous_index(double angle_deg) const
    {
        switch (kind) {
            case AxisKind::fixed:
                return 0.0;
            case AxisKind::square_root:
                // Below 0 (and NaN) as 0, as std::fmax would, without its call.
                return double(count) * std::sqrt((angle_deg > 0.0 ? angle_deg : 0.0) / 90.0);
            case AxisKind::uniform:
            case AxisKind::periodic:
                return angle_deg / step;
        }
        return 0.0;
    }
};

/// The half-difference grid: cells indexed (theta_h, theta_d, phi_d, phi_h).
struct AngularGrid {
    Axis theta_h, theta_d, phi_d, phi_h;
    int cell_count() const { return theta_h.count * theta_d.count * phi_d.count * phi_h.count; }
    int cell_index(int ih, int id, int ipd, int iph) const
    {
        return ((ih * theta_d.count + id) * phi_d.count + ipd) * phi_h.count + iph;
    }
};

struct Sample {
    double theta_i = 0, phi_i = 0, theta_v = 0, phi_v = 0;
    double theta_h = 0, theta_d = 0, phi_h = 0, phi_d = 0;
};

/// The 81 BTF directions: elevations 0..75 step 15 with 1, 6, 12, 18, 20, 24 azimuths.
struct RingDirection {
    double theta = 0, phi = 0;
};
const std::vector<RingDirection>& btf_ring_directions();

struct SamplingPlan {
    PlanOptions options;
    AngularGrid grid;               ///< half-difference representations only
    std::vector<Sample> samples;    ///< the captured, unique samples; index = slot
    std::vector<int> cell_slot;     ///< per grid cell: its slot, or -1 (not captured)
    std::vector<int> nearest_slot;  ///< per grid cell: slot of the nearest captured cell
    int grid_count = 0;             ///< cells (or pairs) before any restriction
    int valid_count = 0;            ///< cells with both directions on or above the horizon
};

/// Bounds on a plan's size, so that a step of 1e-9 (from a command line or a
/// file's header) is refused before anything is computed or allocated: at
/// most this many samples along one axis (0.025 degrees over 90) ...
inline constexpr int kMaxAxisSamples = 3600;
/// ... and this many grid cells in all (a 1 degree isotropic grid has 737 100).
inline constexpr long kMaxGridCells = 4'000'000;

/// Builds the plan, or says which field is wrong and why. A message starts
/// with the PlanOptions field(s) at fault ("step_theta_h: step -5 must be
/// ..."), so that the caller names them as its user knows them: a command-line
/// option, a dataset's header attribute.
Result<SamplingPlan> make_sampling_plan(const PlanOptions& options);

/// A make_sampling_plan message as a command line says it: "step_theta_h: ..."
/// becomes "option --step-theta-h: ..."; other messages are returned as they are.
std::string plan_error_as_option(const std::string& message);

}  // namespace ecoat
