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

/// Unpolarised Fresnel reflectance from outside (index 1) a dielectric of
/// index `ior`, for the cosine of the angle of incidence.
inline double fresnel_dielectric(double cos_i, double ior)
{
    cos_i = std::fmin(1.0, std::fmax(0.0, cos_i));
    const double sin_t = 1.0 / ior * std::sqrt(std::fmax(0.0, 1.0 - cos_i * cos_i));
    if (sin_t >= 1.0) return 1.0;
    const double cos_t = std::sqrt(1.0 - sin_t * sin_t);
    const double rs = (cos_i - ior * cos_t) / (cos_i + ior * cos_t);
    const double rp = (cos_t - ior * cos_i) / (cos_t + ior * cos_i);
    return 0.5 * (rs * rs + rp * rp);
}

/// Cycles' Glossy BSDF (GGX, no Fresnel) for unit wi, wv in the local frame:
/// D G2 / (4 cos_i cos_o) with the height-correlated Smith G2 =
/// 1 / (1 + Lambda_i + Lambda_o), Lambda = (sqrt(1 + alpha^2 tan^2) - 1) / 2.
inline double cycles_ggx_reflection(double alpha, Vec3 wi, Vec3 wv)
{
    if (wi.z <= 0.0 || wv.z <= 0.0) return 0.0;
    const double alpha2 = alpha * alpha;
    auto lambda = [alpha2](double c) {
        const double c2 = c * c;
        const double tan2 = std::fmax(0.0, 1.0 - c2) / std::fmax(c2, 1e-300);
        return 0.5 * (std::sqrt(1.0 + alpha2 * tan2) - 1.0);
    };
    const Vec3 h = normalize(wi + wv);
    const double denom = 1.0 + (alpha2 - 1.0) * h.z * h.z;
    const double d = alpha2 / (kPi * std::fmax(denom * denom, 1e-300));
    const double g2 = 1.0 / (1.0 + lambda(wi.z) + lambda(wv.z));
    return d * g2 / (4.0 * wi.z * wv.z);
}

}  // namespace ecoat::shading
