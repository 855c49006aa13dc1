// ecoat/coating_model.h — procedural coatings: the virtual gonioreflectometer.
//
// A model is evaluable at any tile position (u, v) in [0, 1)^2 (wrapping) and
// any pair of directions in the local frame of angles.h. It returns the BRDF
// in 1/sr, linear Rec.709 RGB. `ecoat synth` samples a model at a plan's
// directions; `synth:NAME` evaluates it exactly (the ground truth).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "ecoat/angles.h"
#include "ecoat/result.h"

namespace ecoat {

struct Rgb {
    float r = 0.f, g = 0.f, b = 0.f;
};

class CoatingModel {
public:
    virtual ~CoatingModel() = default;
    /// BRDF (1/sr) at tile position (u, v) for light wi and camera wv; zero
    /// when either direction lies below the surface.
    virtual Rgb brdf(double u, double v, Vec3 wi, Vec3 wv) const = 0;
    /// The mean BRDF over a square pixel of edge `pixel` (tile units)
    /// centred at (u, v): what a camera pixel of that pitch records.
    virtual Rgb brdf_pixel(double u, double v, double /*pixel*/, Vec3 wi, Vec3 wv) const
    {
        return brdf(u, v, wi, wv);
    }
    /// Physical edge length of one tile, millimetres.
    virtual double tile_size_mm() const = 0;
};

/// "synth:NAME" names a preset's exact model wherever a dataset file can be
/// given; this is the one place that spelling is decoded.
inline constexpr std::string_view kSynthPrefix = "synth:";
/// The preset NAME of a "synth:NAME" spec, or nothing for a file path.
std::optional<std::string> synth_preset(std::string_view spec);

/// Preset names known to `make_coating_model`.
std::vector<std::string> coating_preset_names();

/// Overrides of a preset's parameters: key -> value as text ("0.4", "1,0.5,0.2").
using ModelParameters = std::map<std::string, std::string>;

/// Reads overrides from a JSON object file ({"coverage": 0.4, "flake": [1, 0.8, 0.3]}).
Result<ModelParameters> read_model_parameters(const std::string& path);

/// Builds a preset:
///   lambert        white Lambertian, 1/pi everywhere (the calibration coating)
///   metallic       a simple clear coat over point-sampled metallic flakes
///   vmp, silverdollar, utp, polychromatic, pearl
///                  the physical model (physical_model.cpp) set up after the
///                  paper's four coatings, plus an interference pigment
/// `overrides` change the physical presets' parameters; unknown keys and bad
/// values are refused with the allowed set. Deterministic for a seed.
Result<std::shared_ptr<const CoatingModel>> make_coating_model(std::string_view preset,
                                                               std::uint64_t seed = 1,
                                                               const ModelParameters& overrides = {});

}  // namespace ecoat
