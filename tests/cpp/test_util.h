// Helpers shared by the C++ tests.
#pragma once

#include <filesystem>
#include <fstream>
#include <iterator>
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

/// An OpenEXR file's bytes with its channel list's first channel given pixel
/// type `type` (OpenEXR defines 0, 1 and 2; OpenImageIO aborts on others).
inline std::string with_channel_type(const std::filesystem::path& exr, unsigned char type)
{
    std::ifstream in(exr, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t list = bytes.find("chlist");
    if (list == std::string::npos) throw std::runtime_error("no channel list in " + exr.string());
    const size_t name = list + 7 + 4;                // "chlist\0", then the attribute's int32 size
    bytes[bytes.find('\0', name) + 1] = char(type);  // after the channel's name: its pixel type
    return bytes;
}

/// Writes `bytes` to `path`.
inline void write_bytes(const std::filesystem::path& path, const std::string& bytes)
{
    std::ofstream(path, std::ios::binary) << bytes;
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
