// ecoat/closure_fit.h — a coating as Cycles' own closures, fitted to its data
// (docs/measured.md).
//
// The fit is the sum of three closures the shader hands to Cycles, so that
// they see every light, the world and bounce light through Cycles' own
// sampling:
//   diffuse   Diffuse BSDF of albedo kd:              kd / pi
//   glossy    Glossy BSDF, GGX, colour ks, no Fresnel: ks D G2 / (4 cos_i cos_o)
//   coat      reflection of a dielectric of index n:   w F(n, wi.h) D G2 / (4 cos_i cos_o)
// with alpha = roughness^2 and Cycles' height-correlated Smith G2. The
// shader's emission adds only the data minus this sum. osl/ecoat_fit.h
// evaluates the same sum in the shader.
#pragma once

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "ecoat/angles.h"
#include "ecoat/coating_model.h"
#include "ecoat/lookup.h"
#include "ecoat/plan.h"

namespace ecoat {

struct ClosureFit {
    Rgb diffuse;                    ///< albedo of the Diffuse BSDF
    Rgb glossy;                     ///< colour of the Glossy BSDF (GGX)
    double glossy_roughness = 0.5;  ///< Blender roughness (alpha = roughness^2)
    double coat_weight = 0.0;
    double coat_ior = 1.5;
    double coat_roughness = 0.05;
    /// What the fit leaves for the emission: the cosine-weighted RMS of data
    /// minus fit over the fitted directions, relative to the data's.
    double residual = 1.0;
};

/// The fitted closures' BRDF (1/sr) for light wi and camera wv in the local
/// frame; zero below the surface.
Rgb closure_fit_brdf(const ClosureFit& fit, Vec3 wi, Vec3 wv);

/// Fits the closures to what `evaluator` returns at the tile's centre (a
/// dataset whose tiles are their own means: see mean_tile_dataset) at the
/// direction pairs, by weighted least squares of relative errors: each pair
/// weighted by cos_i cos_o (how much it lights a pixel) over (v + m / 4)^2,
/// v the mean of its value's channels and m the median of the v that are not
/// black; pairs whose value is not finite left out;
/// and, over three rounds, the pairs the last round's fit overshoots
/// weighted 16x, so that the fit follows the data off the highlight and stays
/// at or below it where it can.
/// `coat_ior` is the clear coat's index.
ClosureFit fit_closures(const Evaluator& evaluator, std::span<const DirectionPair> directions,
                        double coat_ior);

/// The direction pairs a dataset captured (both directions within 87 degrees
/// of the normal): where its data is data, not interpolation.
std::vector<DirectionPair> fit_directions(const SamplingPlan& plan);
/// Pairs over the whole hemisphere, dense at the highlight (theta_h on a
/// square-root scale, theta_d every 5 degrees, a few azimuths): for models.
std::vector<DirectionPair> fit_directions();

/// One line for the log: the closures and what they leave.
std::string closure_fit_summary(const ClosureFit& fit);

/// A dataset of `layout`'s header and plan whose tiles are 1 x 1 px, slot s
/// holding means[s]: what the closures, which have no texture, can show.
Result<Dataset> mean_tile_dataset(const Dataset& layout, const std::vector<Rgb>& means);

}  // namespace ecoat
