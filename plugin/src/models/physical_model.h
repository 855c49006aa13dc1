// Parameters of the physical coating model (physical_model.cpp) and the
// paper's four coatings as presets. Internal to the library; users reach the
// parameters through make_coating_model's overrides.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "ecoat/coating_model.h"
#include "ecoat/result.h"

namespace ecoat {

enum class FlakeType { metallic, interference, diffractive };

struct PhysicalParams {
    double coat_ior = 1.5;                           ///< clear coat and binder index
    double coat_alpha = 0.02;                        ///< clear coat GGX roughness
    std::array<double, 3> binder{0.04, 0.04, 0.05};  ///< albedo between flakes
    FlakeType type = FlakeType::metallic;
    double flake_size_um = 18.0;                  ///< median diameter
    double flake_size_sigma = 0.25;               ///< log-normal sigma of the diameter
    double coverage = 0.6;                        ///< area fraction covered by flakes
    double tilt_sigma_deg = 10.0;                 ///< spread of flake normals about N
    double flake_roughness_deg = 1.0;             ///< width of one flake's reflection lobe
    std::array<double, 3> flake{0.9, 0.9, 0.92};  ///< flake reflectance (f0)
    double flake_diffuse = 0.2;                   ///< diffuse share of the flake surface
    double brightness_spread = 0.4;               ///< flake-to-flake reflectance variation
    double film_ior = 2.5;                        ///< interference: film index (TiO2)
    double substrate_ior = 1.6;                   ///< interference: substrate index (mica)
    double film_thickness_nm = 180.0;
    double grating_period_um = 1.4;                           ///< diffractive: grating period
    std::array<double, 3> order_efficiency{0.1, 0.35, 0.15};  ///< orders 0, 1, 2
    double tile_mm = 5.0;                                     ///< physical edge of one tile
    double pixel_samples = 4.0;   ///< most sub-points per pixel edge when a pixel's footprint is integrated
    double sample_spacing = 0.5;  ///< the sub-points' spacing, in median flake diameters
};

/// The preset's parameters, or false when `name` is not a physical preset.
bool physical_preset(const std::string& name, PhysicalParams& out);

/// Sets one parameter from text; fails naming the key, the value and the
/// allowed keys.
Status set_physical_param(PhysicalParams& p, const std::string& key, const std::string& value);

std::shared_ptr<const CoatingModel> make_physical_model(const PhysicalParams& params, std::uint64_t seed);

}  // namespace ecoat
