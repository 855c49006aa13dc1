// Helpers shared by the procedural coatings (coating_model.cpp,
// physical_model.cpp). Internal to the library.
#pragma once

#include <cmath>
#include <cstdint>

#include "ecoat/angles.h"

namespace ecoat::shading {

/// SplitMix64: a stateless hash, so a flake's parameters depend only on the
/// seed and its cell, never on evaluation order (threads, tiles).
inline std::uint64_t mix64(std::uint64_t x)
{
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

/// GGX normal distribution (per projected area) for the half-vector cosine.
inline double ggx_d(double cos_h, double alpha)
{
    if (cos_h <= 0.0) return 0.0;
    double a2 = alpha * alpha, t = cos_h * cos_h * (a2 - 1.0) + 1.0;
    return a2 / (kPi * t * t);
}

/// Smith's masking for GGX, one direction.
inline double smith_g1(double cos_theta, double alpha)
{
    double c2 = cos_theta * cos_theta, tan2 = (1.0 - c2) / std::fmax(c2, 1e-12);
    return 2.0 / (1.0 + std::sqrt(1.0 + alpha * alpha * tan2));
}

}  // namespace ecoat::shading
