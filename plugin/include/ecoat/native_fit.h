// ecoat/native_fit.h — a coating as Cycles' own closures with textures for
// parameters (Native rendering, docs/native.md).
//
// Native draws a coating with plain Cycles/EEVEE nodes, so that it renders on
// every device and engine:
//   base    the fitted closures of closure_fit.h (fitted to each image's lower
//           envelope), their diffuse and glossy colours times a table by the
//           view angle (view_color, indexed by Layer Weight's Facing,
//           1 - cos theta_v)
//   flakes  per texel of the tile, a Glossy BSDF (GGX; Beckmann for
//           isotropic data, beckmann_flakes) of its own colour and
//           roughness about its own normal (tangent space): what the texel
//           shows above the lower envelope
// The flake's BRDF as the data sees it (the data's cosine is the surface's,
// Cycles' closure takes the cosine of its own normal n):
//   c D_n G2_n / (4 (n.wv) wi.z)
// Angles in the local frame of angles.h (N = +z, T = +x, B = +y).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "ecoat/angles.h"
#include "ecoat/closure_fit.h"
#include "ecoat/coating_model.h"
#include "ecoat/dataset.h"
#include "ecoat/lookup.h"
#include "ecoat/plan.h"

namespace ecoat {

/// One texel's flake layer.
struct FlakeTexel {
    Vec3 normal{0.0, 0.0, 1.0};  ///< unit, tangent space (z along the surface normal)
    Rgb color;                   ///< the Glossy BSDF's colour (0: no flake)
    double roughness = 0.5;      ///< Blender roughness (alpha = roughness^2)
};

/// Bins of the base's colour table by Facing = 1 - cos theta_v.
inline constexpr int kViewColorBins = 32;

struct NativeFit {
    ClosureFit base;
    std::vector<Rgb> view_color;     ///< kViewColorBins entries; bin k centred at (k + 0.5) / bins
    int width = 0, height = 0;       ///< the tile's
    std::vector<FlakeTexel> flakes;  ///< [y][x], y as the tile's rows (angles.h's +y)
    /// The flakes' Glossy BSDFs take the Beckmann distribution, not GGX:
    /// isotropic data, whose flakes are broad lobes at tilt 0 and whose GGX
    /// tails lit grazing light far from the mirror direction (docs/native.md).
    bool beckmann_flakes = false;
};

/// Each image's lower envelope, per channel: the value 2% of the tile's
/// texels lie below (robust to a few dead pixels, unlike the minimum). What
/// the base closures are fitted to, so that the residual above them is
/// (almost) never negative.
Rgb lower_envelope(const float* tile, size_t texels);

/// Gathers what the per-texel fit needs one image at a time (a pack streams
/// its images page by page): per texel, the excess over the image's lower
/// envelope, its sum, and its half vectors' sums weighted by it; for
/// isotropic data also the excess itself (a float per texel and image).
///
/// Data that know azimuths (BTF, anisotropic): the flake's normal is the
/// excess-squared-weighted mean half vector, its roughness the one whose lobe
/// spreads over the images as the excess does, its colour the excess's sum
/// over the lobe's. Isotropic data light a texel on a ring of half vectors,
/// which no one lobe can: the flake's azimuth is drawn per texel, and its
/// tilt, roughness and strength minimise the expected squared error over
/// that azimuth (the lobe's mean and variance over its turns), which keeps
/// a flake from being a rare and very bright glint.
class NativeAccumulator {
public:
    /// `lobe`: the BTF specular fix as the lookup resolves it
    /// (LookupOptions::resolve). Where it is on, each pair is fitted to what
    /// Measured shows there (btf_shown_slots: a specular pair shows the closest
    /// other pair's image, the lobe the base's), not to its own image.
    NativeAccumulator(const SamplingPlan& plan, int tile_width, int tile_height,
                      const SpecularLobe& lobe = {});
    /// Image `slot`'s tile ([y][x][rgb]) and its lower envelope, counted for
    /// every pair that shows it.
    void add(int slot, const float* tile, Rgb low);
    /// The fit: per texel the flake, per coating the view table for `base`
    /// (the closures fitted to `lows`, each image's lower envelope).
    /// Isotropic data do not say a flake's azimuth: it is drawn per texel from
    /// `seed`. Spreads the model tables over `threads` (0: all cores).
    NativeFit finish(const ClosureFit& base, std::span<const Rgb> lows, std::uint64_t seed = 1,
                     int threads = 0) const;

    /// One texel's sums.
    struct Sums {
        double weight = 0.0;         ///< the excess's luminance integrated over the directions
        double spread_weight = 0.0;  ///< its sum weighted by cos_i cos_v only
        Vec3 h1, h2;                 ///< half vectors weighted by that, and by its square
        double rgb[3] = {0, 0, 0};
    };

private:
    void add_pair(int slot, const float* tile, Rgb low);

    const SamplingPlan& plan_;
    int width_, height_;
    bool isotropic_;
    // BTF with the specular fix: the slot whose image each slot shows, and
    // per slot the slots that show its image. Empty: each shows its own.
    std::vector<int> shown_;
    std::vector<std::vector<int>> shown_by_;
    SpecularLobe lobe_;  // BTF: the fix's lobe, which Native's Glossy carries
    std::vector<Sums> sums_;
    // Isotropic data: each texel's excess (luminance) per captured pair, for
    // the least-squares fit of a flake whose azimuth the data do not give.
    std::vector<int> pair_of_slot_;
    size_t pairs_ = 0;
    std::vector<float> excess_;
};

/// The Native BRDF (1/sr) at texel (x, y) for light wi and camera wv.
Rgb native_brdf(const NativeFit& fit, int x, int y, Vec3 wi, Vec3 wv);

/// The other way to distil flakes, after NVIDIA's AxF-to-MDL translation:
/// flake normals drawn from the data's distribution of tilts (azimuths at
/// random), each texel's colour and roughness drawn from the texels' own, so
/// that the statistics hold but no texel is where the data has it.
NativeFit statistical_flakes(const NativeFit& direct, std::uint64_t seed = 1);

/// How far a Native fit is from what Measured shows at the captured images
/// (both directions within 87 degrees; a BTF with the specular fix: the
/// images it shows and its lobe), each weighted as the fit weighs it: the RMS
/// of the luminance's error over the RMS of the data's, per texel and of the
/// tile's mean.
struct NativeError {
    double texel = 0.0;  ///< per texel
    double mean = 0.0;   ///< of each image's mean over the tile
};
NativeError native_fit_error(const Dataset& dataset, const NativeFit& fit);

/// The base closures fitted to each image's lower envelope `lows` (a dataset
/// of `layout`'s plan; the clear coat's index from its header, else 1.5).
ClosureFit fit_base(const Dataset& layout, const std::vector<Rgb>& lows, const LookupOptions& options);

/// The whole fit from a dataset in memory (the pack streams the same steps).
NativeFit fit_native(const Dataset& dataset, std::uint64_t seed = 1);

}  // namespace ecoat
