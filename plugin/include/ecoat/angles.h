// ecoat/angles.h — directions and Rusinkiewicz half-difference angles.
//
// Conventions, stated once for the whole library (docs/design.md):
//   * Local shading frame: normal N = +z, tangent T = +x, bitangent B = +y.
//   * A direction with elevation theta and azimuth phi is
//     (sin(theta) cos(phi), sin(theta) sin(phi), cos(theta)).
//   * Functions whose names end in `_deg` take and return degrees; all other
//     angle arguments are radians. Elevations lie in [0, 90] degrees above the
//     surface; azimuths are returned in [0, 360) degrees.
//   * wi points from the surface towards the light, wv towards the camera.
#pragma once

#include <cmath>

namespace ecoat {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDegToRad = kPi / 180.0;
inline constexpr double kRadToDeg = 180.0 / kPi;

struct Vec3 {
    double x = 0.0, y = 0.0, z = 0.0;
};

inline Vec3 operator+(Vec3 a, Vec3 b)
{
    return {a.x + b.x, a.y + b.y, a.z + b.z};
}
inline Vec3 operator-(Vec3 a, Vec3 b)
{
    return {a.x - b.x, a.y - b.y, a.z - b.z};
}
inline Vec3 operator*(double s, Vec3 a)
{
    return {s * a.x, s * a.y, s * a.z};
}
inline double dot(Vec3 a, Vec3 b)
{
    return a.x * b.x + a.y * b.y + a.z * b.z;
}
inline double length(Vec3 a)
{
    return std::sqrt(dot(a, a));
}
inline Vec3 normalize(Vec3 a)
{
    return (1.0 / length(a)) * a;
}
inline Vec3 cross(Vec3 a, Vec3 b)
{
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

/// Unit direction of elevation `theta` and azimuth `phi` (radians).
inline Vec3 spherical_direction(double theta, double phi)
{
    return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

/// Elevation/azimuth of a direction, both in degrees, elevation in [0, 180],
/// azimuth in [0, 360). A direction on the pole has azimuth 0.
struct SphericalDeg {
    double theta = 0.0, phi = 0.0;
};

/// Wraps an angle in degrees into [0, 360).
inline double wrap_degrees(double a)
{
    double r = std::fmod(a, 360.0);
    if (r < 0.0) r += 360.0;
    return r >= 360.0 ? 0.0 : r;
}

/// x clamped to [-1, 1] as std::fmax(-1, std::fmin(1, x)) clamps it (NaN
/// gives 1), without the library calls those are in a build without
/// -ffast-math.
inline double clamp_unit(double x)
{
    return x < 1.0 ? (x > -1.0 ? x : -1.0) : 1.0;
}

/// Azimuth of a unit direction in degrees, [0, 360); 0 on the pole.
inline double azimuth_deg(Vec3 unit)
{
    double rho = std::sqrt(unit.x * unit.x + unit.y * unit.y);  // a unit vector: no overflow to guard
    return wrap_degrees(rho < 1e-12 ? 0.0 : std::atan2(unit.y, unit.x) * kRadToDeg);
}

inline SphericalDeg spherical_angles_deg(Vec3 w)
{
    w = normalize(w);
    return {std::acos(clamp_unit(w.z)) * kRadToDeg, azimuth_deg(w)};
}

inline Vec3 direction_deg(double theta_deg, double phi_deg)
{
    return spherical_direction(theta_deg * kDegToRad, phi_deg * kDegToRad);
}

/// Half-difference angles in degrees (Rusinkiewicz 1998).
struct HalfDiffDeg {
    double theta_h = 0.0;  ///< elevation of the half vector H, [0, 90]
    double phi_h = 0.0;    ///< azimuth of H in the tangent frame, [0, 360)
    double theta_d = 0.0;  ///< angle between wi and H, [0, 90]
    double phi_d = 0.0;    ///< azimuth of wi about H, [0, 360)
};

// Rotations about x, y and z by angle a (radians, right-handed), applied to v.
inline Vec3 rotate_x(Vec3 v, double a)
{
    double c = std::cos(a), s = std::sin(a);
    return {v.x, c * v.y - s * v.z, s * v.y + c * v.z};
}
inline Vec3 rotate_z(Vec3 v, double a)
{
    double c = std::cos(a), s = std::sin(a);
    return {c * v.x - s * v.y, s * v.x + c * v.y, v.z};
}
inline Vec3 rotate_y(Vec3 v, double a)
{
    double c = std::cos(a), s = std::sin(a);
    return {c * v.x + s * v.z, v.y, -s * v.x + c * v.z};
}

/// Below this length of H's projection onto the surface, H counts as the
/// normal and its azimuth as undefined.
inline constexpr double kPoleEpsilon = 1e-9;

/// The arc cosine of x in [-1, 1] in radians, to within 2e-8 (Abramowitz and
/// Stegun, Handbook of Mathematical Functions, 4.4.46: sqrt(1 - x) times a
/// polynomial of degree 7 on [0, 1], and pi minus that below 0). What lookups
/// use (`HalfDiffWanted`): cheaper than the C library's, and well within
/// the finest plan's cell.
inline double acos_approx(double x)
{
    const double f = std::fabs(x);
    double p = -0.0012624911;
    p = p * f + 0.0066700901;
    p = p * f - 0.0170881256;
    p = p * f + 0.0308918810;
    p = p * f - 0.0501743046;
    p = p * f + 0.0889789874;
    p = p * f - 0.2145988016;
    p = p * f + 1.5707963050;
    const double a = std::sqrt(1.0 - f) * p;
    return x < 0.0 ? kPi - a : a;
}

/// Which half-difference angles a caller needs beyond theta_h (a lookup needs
/// only those its grid varies); those left out stay 0. `approximate`: the
/// elevations' arc cosines by acos_approx (within 2e-8 rad, 1.2e-6 degrees),
/// as lookups take them; plans and imports keep the library's.
struct HalfDiffWanted {
    bool theta_d = true, phi_h = true, phi_d = true;
    bool approximate = false;
};

/// H = normalize(wi + wv); D = Ry(-theta_h) Rz(-phi_h) wi. The directions need
/// not be normalised but must not be opposite. With H on the normal
/// (theta_h = 0) only phi_h + phi_d is defined; phi_h is then 0 and phi_d = phi_i.
/// The rotations' cosines and sines are read off H itself (cos phi_h =
/// H.x / rho, sin theta_h = rho, ...), so D costs no trigonometry, and only
/// the angles `want` names are computed (for the bivariate isotropic grid,
/// two acos() in all).
inline HalfDiffDeg half_diff_from_directions(Vec3 wi, Vec3 wv, HalfDiffWanted want = {})
{
    // Unit already (as a lookup's directions mostly are): kept as they are,
    // which saves a square root and a division on the chain to the angles.
    auto unit = [](Vec3 w) {
        const double n2 = dot(w, w);
        return std::fabs(n2 - 1.0) <= 4e-16 ? w : (1.0 / std::sqrt(n2)) * w;
    };
    wi = unit(wi);
    wv = unit(wv);
    Vec3 h = normalize(wi + wv);
    const double rho2 = h.x * h.x + h.y * h.y;  // sin^2 theta_h
    auto elevation = [&](double cosine) {
        return (want.approximate ? acos_approx(clamp_unit(cosine)) : std::acos(clamp_unit(cosine))) *
               kRadToDeg;
    };
    HalfDiffDeg a;
    const bool pole = rho2 < kPoleEpsilon * kPoleEpsilon;  // H on the normal: D = wi
    if (!pole) {
        a.theta_h = elevation(h.z);
        if (want.phi_h) a.phi_h = wrap_degrees(std::atan2(h.y, h.x) * kRadToDeg);
    }
    if (want.phi_d) {
        Vec3 d = wi;
        if (!pole) {
            const double rho = std::sqrt(rho2);
            const double c = h.x / rho, s = h.y / rho;  // cos, sin of phi_h
            const double along = c * wi.x + s * wi.y;   // Rz(-phi_h) wi, its x
            d = {h.z * along - rho * wi.z, c * wi.y - s * wi.x, rho * along + h.z * wi.z};
        }
        if (want.approximate) {
            // D is a unit vector (wi turned): spherical_angles_deg's angles
            // without its normalising.
            a.theta_d = elevation(d.z);
            a.phi_d = azimuth_deg(d);
        } else {
            SphericalDeg ds = spherical_angles_deg(d);
            a.theta_d = ds.theta;
            a.phi_d = ds.phi;
        }
    } else if (want.theta_d) {
        // D's z is H . wi: the rotation that turns H onto the normal keeps it.
        a.theta_d = elevation(pole ? wi.z : dot(h, wi));
    }
    return a;
}

struct DirectionPair {
    Vec3 wi, wv;
};

/// Inverse: wi = Rz(phi_h) Ry(theta_h) D(theta_d, phi_d), wv = 2 (H.wi) H - wi.
inline DirectionPair directions_from_half_diff(const HalfDiffDeg& a)
{
    Vec3 d = direction_deg(a.theta_d, a.phi_d);
    Vec3 wi = rotate_z(rotate_y(d, a.theta_h * kDegToRad), a.phi_h * kDegToRad);
    Vec3 h = direction_deg(a.theta_h, a.phi_h);
    Vec3 wv = 2.0 * dot(h, wi) * h - wi;
    return {wi, wv};
}

/// Snell refraction through a flat interface with the normal +z: from above
/// (index 1) into a layer of index `ior`, and back out. Both directions point
/// away from the surface. Out of the layer, a direction beyond the critical
/// angle has no counterpart: `refract_out_of` then returns false.
inline Vec3 refract_into(Vec3 w, double ior)
{
    w = normalize(w);
    return normalize(
        Vec3{w.x / ior, w.y / ior, std::sqrt(std::fmax(0.0, 1.0 - (w.x * w.x + w.y * w.y) / (ior * ior)))});
}
inline bool refract_out_of(Vec3 w, double ior, Vec3& out)
{
    w = normalize(w);
    double t2 = (w.x * w.x + w.y * w.y) * ior * ior;
    if (t2 >= 1.0 || w.z <= 0.0) return false;
    out = Vec3{w.x * ior, w.y * ior, std::sqrt(1.0 - t2)};
    return true;
}

/// Folds phi_d (degrees) into [0, 90] using reciprocity (phi_d -> phi_d + 180)
/// and bilateral symmetry (phi_d -> 180 - phi_d).
inline double fold_phi_d_deg(double phi_d)
{
    double p = std::fmod(wrap_degrees(phi_d), 180.0);  // reciprocity
    if (p > 90.0) p = 180.0 - p;                       // bilateral symmetry
    return p;
}

}  // namespace ecoat
