// Helpers shared by the C++ tests.
#pragma once

#include <filesystem>
#include <random>
#include <stdexcept>
#include <string>

#include "ecoat/dataset.h"

namespace ecoat::test {

/// A fresh, empty folder for one test.
inline std::filesystem::path temp_dir(const std::string& name)
{
    std::filesystem::path p = std::filesystem::path(ECOAT_TEST_TMP) / name;
    std::filesystem::remove_all(p);
    std::filesystem::create_directories(p);
    return p;
}

/// A small dataset whose every texel holds a distinct, known value.
inline Dataset numbered_dataset(Representation r = Representation::bivariate_isotropic, int tile = 4)
{
    DatasetHeader h;
    h.plan = PlanOptions::paper_defaults(r);
    h.tile_width = h.tile_height = tile;
    h.source = "test";
    Dataset d = make_empty_dataset(h).take();
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> uni(0.0f, 2.0f);
    for (float& v : d.texels) v = uni(rng);
    return d;
}

/// A dataset sampled from a preset (paper steps).
inline Dataset synth_dataset(const char* preset, std::uint64_t seed, int tile,
                             Representation r = Representation::bivariate_isotropic)
{
    DatasetHeader h;
    h.plan = PlanOptions::paper_defaults(r);
    h.tile_width = h.tile_height = tile;
    Dataset d = make_empty_dataset(h).take();
    auto model = make_coating_model(preset, seed);
    // A test of a preset that fails to build or fill fails here, loudly.
    if (!model.ok()) throw std::runtime_error("synth_dataset: " + model.error());
    if (Status st = fill_from_model(d, **model, 2); !st)
        throw std::runtime_error("synth_dataset: " + st.error());
    return d;
}

}  // namespace ecoat::test
