// ecoat/world.h — the world's light for the shader: a table of directions
// drawn from an environment's radiance (ecoat_contract.h,
// ECOAT_WORLD_TABLE_SIDE), so that the shader can weight the data by the world
// where the world is bright (docs/measured.md).
//
// The environment is an equirectangular image in Cycles' convention (its
// centre faces +X, its top +Z: u = 0.5 - atan2(y, x) / 2 pi, v = 1 -
// acos(z) / pi), looked up through a Mapping node's rotation (Euler XYZ,
// radians: the image is read at R d for world direction d), times the
// Background's strength; or a uniform colour. Its radiance, averaged onto a
// 2:1 grid, gives each texel the probability 0.9 luminance x solid angle
// (normalised) + 0.1 solid angle / 4 pi, so no direction is left out; the
// table holds SIDE^2 directions drawn with stratified numbers in the
// cumulative distribution's order, each jittered within its texel, and each
// one's radiance over its pdf. The mean over the table of
// f(d) (L / pdf)(d) estimates the integral of f L over the sphere.
//
// The world's map beside it holds, for every direction of the image, the
// radiance and the pdf of the table's distribution there: what the shader
// needs to weight its own draws from the fitted closures' lobes against the
// table's (multiple importance sampling, docs/measured.md).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "ecoat/angles.h"
#include "ecoat/coating_model.h"
#include "ecoat/result.h"

namespace ecoat {

struct WorldOptions {
    std::string image;         ///< an equirectangular image OpenImageIO reads, or empty
    std::optional<Rgb> color;  ///< a uniform world instead of an image
    double strength = 1.0;     ///< the Background's strength
    Vec3 rotation;             ///< the Mapping node's rotation, Euler XYZ, radians
    int resolution = 256;      ///< rows of the grid the distribution is built on
    /// The image's colour space as Blender names it (its Image's colour
    /// space), converted to the config's scene_linear role with OpenColorIO;
    /// empty: the pixels are scene-linear already.
    std::string colorspace;
    std::string ocio_config;  ///< the OpenColorIO config that names it (Blender's); empty: $OCIO
    std::uint64_t seed = 1;   ///< the table's jitter
};

struct WorldSample {
    Vec3 direction;  ///< unit, world space
    Rgb weight;      ///< radiance over pdf (W m^-2)
};

/// The world's map: the grid the table was drawn from, equirectangular in
/// the image's own directions (Cycles' convention, before the rotation; the
/// shader turns a world direction d into R d first), its top row the zenith;
/// per texel the radiance (RGB) and the pdf of the table's distribution (1/sr,
/// alpha) within it.
struct WorldMap {
    int width = 0, height = 0;
    std::vector<float> rgba;  ///< rows from the zenith down, 4 floats a texel
};

/// The table and the map of one world, from one read of its image.
struct WorldLight {
    std::vector<WorldSample> samples;  ///< SIDE^2 of them
    WorldMap map;
};

/// The table's SIDE^2 samples and the map, or a message naming the image and
/// its problem.
Result<WorldLight> world_light(const WorldOptions& options);

/// The table's SIDE^2 samples alone (world_light's).
Result<std::vector<WorldSample>> world_samples(const WorldOptions& options);

/// Writes the table as a float OpenEXR texture (SIDE x 2 SIDE px), under a
/// temporary name first, renamed into place.
Status write_world_table(const std::vector<WorldSample>& samples, const std::string& path);

/// Writes the map as an RGBA float OpenEXR texture, the same way.
Status write_world_map(const WorldMap& map, const std::string& path);

}  // namespace ecoat
