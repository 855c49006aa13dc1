// ecoat_lights.h — Cycles' lights, evaluated in the shader (SPEC §7).
//
// Units follow Cycles, so that a white Lambertian dataset (BRDF 1/pi) renders
// as Cycles' Diffuse BSDF under the same light:
//   point, spot  intensity P / (4 pi) W/sr (a spot masked by its cone); with a
//                radius, a sphere of radiance P / (4 pi^2 r^2), or with soft
//                falloff (Blender's default) a disk of radius r facing the
//                shading point whose points have intensity P / (4 pi) cos
//   sun          irradiance S W/m^2 on a surface facing it, spread over a cone
//                of the sun's angle
//   area         one-sided Lambertian emitter of radiance P / (pi A), A the
//                area of the square, rectangle, disk or ellipse
// Lights with extent are integrated with a stratified n x n set of samples
// (one by default), jittered in their strata anew for each camera sample, so
// that a pixel's samples integrate the light; each casts its own shadow ray.

//
// Light types (ECOAT_LIGHT_*) and area shapes (ECOAT_SHAPE_*) come from
// ecoat_contract.h, which the add-on reads too. Helpers read their arguments
// only.
#include "ecoat_contract.h"

// One scene light, in world space and Cycles' units.
struct EcoatLight {
    int type;
    point position;
    vector rotation;  // world-space Euler XYZ, radians
    vector scale;     // world-space scale
    color radiant;    // colour times power (W, or W/m^2 for the sun)
    float size;       // point/spot radius, sun angle (radians), area size
    float size_y;     // area rectangle/ellipse height
    int shape;        // area shape
    int sphere;       // point/spot with a radius: 1 sphere, 0 soft-falloff disk
    float spot_size;  // full cone angle, radians
    float spot_blend; // [0, 1]
};

// Rotation of Blender's Euler XYZ mode: R = Rz(z) Ry(y) Rx(x).
vector ecoat_euler_xyz(vector v, vector e)
{
    float cx = cos(e[0]), sx = sin(e[0]);
    float cy = cos(e[1]), sy = sin(e[1]);
    float cz = cos(e[2]), sz = sin(e[2]);
    vector a = vector(v[0], cx * v[1] - sx * v[2], sx * v[1] + cx * v[2]);
    vector b = vector(cy * a[0] + sy * a[2], a[1], -sy * a[0] + cy * a[2]);
    return vector(cz * b[0] - sz * b[1], sz * b[0] + cz * b[1], b[2]);
}

// Concentric map of the unit square onto the unit disk (Shirley and Chiu).
void ecoat_square_to_disk(float a, float b, output float x, output float y)
{
    float sa = 2.0 * a - 1.0, sb = 2.0 * b - 1.0;
    if (sa == 0.0 && sb == 0.0) {
        x = 0.0;
        y = 0.0;
        return;
    }
    float r, phi;
    if (fabs(sa) > fabs(sb)) {
        r = sa;
        phi = M_PI / 4.0 * (sb / sa);
    } else {
        r = sb;
        phi = M_PI / 2.0 - M_PI / 4.0 * (sa / sb);
    }
    x = r * cos(phi);
    y = r * sin(phi);
}

// A unit direction in a cone of half-angle `half_angle` about `axis`, uniform in
// solid angle, at stratum (a, b) in [0, 1)^2.
vector ecoat_cone_direction(vector axis, float half_angle, float a, float b)
{
    float cos_max = cos(half_angle);
    float cos_t = 1.0 - a * (1.0 - cos_max);
    float sin_t = sqrt(max(0.0, 1.0 - cos_t * cos_t));
    float phi = 2.0 * M_PI * b;
    vector t = fabs(axis[0]) > 0.9 ? vector(0, 1, 0) : vector(1, 0, 0);
    vector u = normalize(cross(axis, t));
    vector v = cross(axis, u);
    return normalize(cos_t * axis + sin_t * (cos(phi) * u + sin(phi) * v));
}

// 1 when the segment from the shading point towards `dir` is unblocked over
// `dist`; the ray starts a little off the surface on the light's side (from
// P itself it sometimes hits its own triangle).
float ecoat_visible(vector dir, float dist)
{
    vector ng = dot(Ng, dir) < 0.0 ? -Ng : Ng;
    float eps = 1e-5 * max(1.0, max(fabs(P[0]), max(fabs(P[1]), fabs(P[2]))));
    return trace(P + eps * ng, dir, "maxdist", dist - eps) ? 0.0 : 1.0;
}

// Cycles' spot mask for a direction from the light to the shading point.
float ecoat_spot_mask(EcoatLight l, vector from_light)
{
    vector axis = normalize(ecoat_euler_xyz(vector(0, 0, -1), l.rotation));
    float cos_half = cos(0.5 * l.spot_size);
    float t = dot(from_light, axis);
    if (l.spot_blend <= 0.0)
        return t > cos_half ? 1.0 : 0.0;
    return smoothstep(0.0, 1.0, (t - cos_half) / ((1.0 - cos_half) * l.spot_blend));
}
