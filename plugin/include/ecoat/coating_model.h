// ecoat/coating_model.h — procedural coatings: the virtual gonioreflectometer.
//
// A model is evaluable at any tile position (u, v) in [0, 1)^2 (wrapping) and
// any pair of directions in the local frame of angles.h. It returns the BRDF
// in 1/sr, linear Rec.709 RGB. `ecoat synth` samples a model at a plan's
// directions; `synth:NAME` evaluates it exactly (the ground truth).
#pragma once

#include <cstdint>
#include <memory>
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
    /// Physical edge length of one tile, millimetres.
    virtual double tile_size_mm() const = 0;
};

/// Preset names known to `make_coating_model`.
std::vector<std::string> coating_preset_names();

/// Builds a preset: `lambert` (white Lambertian, 1/pi everywhere: the
/// calibration coating) or `metallic` (a clear coat over randomly oriented
/// metallic flakes). Deterministic for a seed.
Result<std::shared_ptr<const CoatingModel>> make_coating_model(std::string_view preset,
                                                               std::uint64_t seed = 1);

}  // namespace ecoat
