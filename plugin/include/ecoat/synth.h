// ecoat/synth.h — a dataset sampled from a procedural model (`ecoat synth`).
//
// The model stands in for a gonioreflectometer: every captured sample of the
// plan is evaluated at each tile pixel, and a BTF gets the specular fix's lobe
// fitted against the model itself (docs/design.md).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "ecoat/coating_model.h"
#include "ecoat/dataset.h"
#include "ecoat/plan.h"
#include "ecoat/result.h"

namespace ecoat {

struct SynthOptions {
    std::string preset;          ///< a name of coating_preset_names()
    ModelParameters parameters;  ///< overrides of the preset's parameters
    PlanOptions plan;
    int tile_size = 64;      ///< tile edge, px
    std::uint64_t seed = 1;  ///< the model's random seed
    /// The camera's pixel pitch, mm: sets the tile's physical size to
    /// tile_size x pitch (the parameter tile_mm). Nothing: the preset's own.
    std::optional<double> pixel_pitch_mm;
    int threads = 0;  ///< for sampling; 0: all cores
};

/// Samples the model into a dataset; the message says which option is wrong.
Result<Dataset> synthesize_dataset(const SynthOptions& options);

}  // namespace ecoat
