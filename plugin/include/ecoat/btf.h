// ecoat/btf.h — the BTF representation: 81 x 81 ring directions (docs/design.md),
// barycentric interpolation over the 3 closest directions on each side
// (9 images, docs/design.md), and the specular fix (docs/design.md).
//
// Angles in degrees, directions in the local frame of angles.h. Barycentric
// weights are computed in the azimuthal equidistant plane of the hemisphere,
// (x, y) = theta (cos phi, sin phi), where the rings are concentric circles.
#pragma once

#include <array>
#include <vector>

#include "ecoat/angles.h"
#include "ecoat/coating_model.h"
#include "ecoat/contract.h"

namespace ecoat {

/// The 3 ring directions closest to a direction, and their barycentric
/// weights (negative ones clamped to 0, the rest renormalised; a direction
/// beyond the outer ring thus takes the nearest captured values).
struct BtfNeighbours {
    std::array<int, 3> index{};
    std::array<double, 3> weight{};
};
BtfNeighbours btf_neighbours(Vec3 w);

/// Index of the ring direction mirrored about the normal (phi + 180).
int btf_mirror(int direction);

/// The specular fix: for each slot (light i, camera v, slot = i * 81 + v),
/// the slot whose values it shows. Specular pairs (v = mirror of i) show the
/// closest non-specular pair with the same light; all others show themselves.
std::vector<int> btf_specular_replacement();

/// The Phong lobe with Schlick's Fresnel that stands in for the highlight:
/// f = k mix(c_s, 1, w) max(0, R.V)^alpha, w = (1 - max(0, H.V))^5.
struct SpecularLobe {
    double k = 0.0;
    Rgb color{1.f, 1.f, 1.f};  ///< c_s
    double alpha = 100.0;
    bool enabled = false;

    Rgb evaluate(Vec3 wi, Vec3 wv) const;
};

}  // namespace ecoat

namespace ecoat {

/// One observation for fitting the lobe: what the lobe should add at (wi, wv).
struct LobeSample {
    Vec3 wi, wv;
    Rgb residual;
};

/// Least squares fit of k, c_s and alpha to residuals: for each alpha of a
/// logarithmic grid (1 to 10^4) the lobe is linear in (k c_s, k), solved by
/// its normal equations; the alpha with the smallest squared error wins.
/// Returns a disabled lobe when the residuals show no highlight.
SpecularLobe fit_specular_lobe(const std::vector<LobeSample>& samples);

}  // namespace ecoat
