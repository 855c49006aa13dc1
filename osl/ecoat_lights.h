// ecoat_lights.h — Cycles' lights, evaluated in the shader (docs/measured.md).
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
#ifndef ECOAT_LIGHTS_H
#define ECOAT_LIGHTS_H

//
// Light types (ECOAT_LIGHT_*) and area shapes (ECOAT_SHAPE_*) come from
// ecoat_contract.h, which the add-on reads too. Helpers read their arguments
// only.
#include "ecoat_contract.h"

// One scene light, in world space and Cycles' units.
struct EcoatLight {
    int type;
    point position;
    vector axis_u;    // the light's local x, y and z axes in world space
    vector axis_v;
    vector axis_w;
    vector scale;     // world-space scale
    color radiant;    // colour times power (W, or W/m^2 for the sun)
    float size;       // point/spot radius, sun angle (radians), area size
    float size_y;     // area rectangle/ellipse height
    int shape;        // area shape
    int sphere;       // point/spot with a radius: 1 sphere, 0 soft-falloff disk
    float spot_size;  // full cone angle, radians
    float spot_blend; // [0, 1]
};

// The axes of Blender's Euler XYZ rotation R = Rz(z) Ry(y) Rx(x): the
// columns of R, where it turns x, y and z.
void ecoat_euler_axes(vector e, output vector ax, output vector ay, output vector az)
{
    float cx = cos(e[0]), sx = sin(e[0]);
    float cy = cos(e[1]), sy = sin(e[1]);
    float cz = cos(e[2]), sz = sin(e[2]);
    ax = vector(cy * cz, cy * sz, -sy);
    ay = vector(sx * sy * cz - cx * sz, sx * sy * sz + cx * cz, sx * cy);
    az = vector(cx * sy * cz + sx * sz, cx * sy * sz - sx * cz, cx * cy);
}

// R v for that rotation.
vector ecoat_euler_xyz(vector v, vector e)
{
    vector ax, ay, az;
    ecoat_euler_axes(e, ax, ay, az);
    return v[0] * ax + v[1] * ay + v[2] * az;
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
float ecoat_visible(point p, vector ng_in, vector dir, float dist)
{
    vector ng = dot(ng_in, dir) < 0.0 ? -ng_in : ng_in;
    float eps = 1e-5 * max(1.0, max(fabs(p[0]), max(fabs(p[1]), fabs(p[2]))));
    return trace(p + eps * ng, dir, "maxdist", dist - eps) ? 0.0 : 1.0;
}

// Cycles' spot mask for a direction from the light to the shading point.
float ecoat_spot_mask(EcoatLight l, vector from_light)
{
    vector axis = -l.axis_w;
    float cos_half = cos(0.5 * l.spot_size);
    float t = dot(from_light, axis);
    if (l.spot_blend <= 0.0)
        return t > cos_half ? 1.0 : 0.0;
    return smoothstep(0.0, 1.0, (t - cos_half) / ((1.0 - cos_half) * l.spot_blend));
}

// Samples light l takes at the shading point P: m x m (m = strata, at least
// 1) for a light with extent, 1 for a point (a point or spot without radius,
// or the shading point inside its sphere) and for a sun without angle, 0 for
// a light that is off, dark or without area.
int ecoat_light_sample_count(EcoatLight l, point p, int strata)
{
    int m = max(strata, 1);
    if (l.type == ECOAT_LIGHT_OFF || max(l.radiant[0], max(l.radiant[1], l.radiant[2])) <= 0.0)
        return 0;
    if (l.type == ECOAT_LIGHT_SUN)
        return l.size > 0.0 ? m * m : 1;
    if (l.type == ECOAT_LIGHT_POINT || l.type == ECOAT_LIGHT_SPOT)
        return l.size <= 0.0 || l.size >= distance(l.position, p) ? 1 : m * m;
    int stretched = l.shape == ECOAT_SHAPE_RECTANGLE || l.shape == ECOAT_SHAPE_ELLIPSE;
    float len_v = stretched ? l.size_y : l.size;
    return l.size * l.scale[0] * len_v * l.scale[1] > 0.0 ? m * m : 0;
}

// Sample s of the `count` (ecoat_light_sample_count) light l takes at P, the
// strata jittered by (jitter_a, jitter_b) in [0, 1)^2: the unit direction wi
// towards it, the distance its shadow ray travels, and the weight that turns
// the BRDF (1/sr) into the sample's share of reflected radiance: its
// irradiance over the sample count, cos_i included. 0 when it adds nothing
// (below the surface, outside a spot's cone, on the back of an area light).
int ecoat_light_sample(EcoatLight l, point p, normal n, int count, int s, float jitter_a, float jitter_b,
                       output vector wi, output float dist, output color weight)
{
    int m = max((int)floor(sqrt((float)count) + 0.5), 1);
    float a = (s / m + jitter_a) / m, c = (s % m + jitter_b) / m;
    weight = color(0);
    dist = 0.0;
    wi = n;
    if (l.type == ECOAT_LIGHT_SUN) {
        vector to_sun = l.axis_w;
        wi = l.size > 0.0 ? ecoat_cone_direction(to_sun, 0.5 * l.size, a, c) : to_sun;
        dist = 1e7;
        float cos_i = dot(n, wi);
        if (cos_i <= 0.0)
            return 0;
        weight = l.radiant * (cos_i / count);
        return 1;
    }
    if (l.type == ECOAT_LIGHT_POINT || l.type == ECOAT_LIGHT_SPOT) {
        vector to_light = l.position - p;
        float d2 = dot(to_light, to_light);
        if (d2 <= 0.0)
            return 0;
        float d = sqrt(d2);
        vector centre_dir = to_light / d;
        float mask = l.type == ECOAT_LIGHT_SPOT ? ecoat_spot_mask(l, -centre_dir) : 1.0;
        if (mask <= 0.0)
            return 0;
        float r = l.size;
        if (r <= 0.0 || r >= d) {
            // A point: intensity P / (4 pi) over d^2.
            wi = centre_dir;
            dist = d;
            float cos_i = dot(n, wi);
            if (cos_i <= 0.0)
                return 0;
            weight = l.radiant * (mask * cos_i / (4.0 * M_PI * d2));
            return 1;
        }
        if (l.sphere) {
            // A sphere: radiance P / (4 pi^2 r^2) over the visible cap.
            float half_angle = asin(r / d);
            float solid_angle = 2.0 * M_PI * (1.0 - cos(half_angle));
            wi = ecoat_cone_direction(centre_dir, half_angle, a, c);
            dist = d - r;
            float cos_i = dot(n, wi);
            if (cos_i <= 0.0)
                return 0;
            weight = l.radiant * (mask * cos_i * solid_angle / count / (4.0 * M_PI * M_PI * r * r));
            return 1;
        }
        // Soft falloff (Blender's default): a disk of radius r facing the
        // shading point, each of its points of intensity P / (4 pi) cos(phi).
        vector away = -centre_dir;
        vector e1 = normalize(cross(away, fabs(away[0]) > 0.9 ? vector(0, 1, 0) : vector(1, 0, 0)));
        vector e2 = cross(away, e1);
        float x, y;
        ecoat_square_to_disk(a, c, x, y);
        vector w = l.position + r * (x * e1 + y * e2) - p;
        float t2 = dot(w, w);
        dist = sqrt(t2);
        wi = w / dist;
        float cos_i = dot(n, wi);
        float cos_phi = dot(away, -wi);
        if (cos_i <= 0.0 || cos_phi <= 0.0)
            return 0;
        weight = l.radiant * (mask * cos_i * cos_phi / t2 / count / (4.0 * M_PI));
        return 1;
    }
    // Area light: one-sided, emitting along its -Z axis, radiance P / (pi A):
    // L_e dA = P / (pi A) * A / count.
    vector axis_u = l.axis_u, axis_v = l.axis_v, facing = -l.axis_w;
    int stretched = l.shape == ECOAT_SHAPE_RECTANGLE || l.shape == ECOAT_SHAPE_ELLIPSE;
    float len_u = l.size * l.scale[0];
    float len_v = (stretched ? l.size_y : l.size) * l.scale[1];
    float x = a - 0.5, y = c - 0.5;
    if (l.shape == ECOAT_SHAPE_DISK || l.shape == ECOAT_SHAPE_ELLIPSE) {
        ecoat_square_to_disk(a, c, x, y);
        x *= 0.5;
        y *= 0.5;
    }
    vector w = l.position + x * len_u * axis_u + y * len_v * axis_v - p;
    float d2 = dot(w, w);
    if (d2 <= 0.0)
        return 0;
    dist = sqrt(d2);
    wi = w / dist;
    float cos_l = dot(-wi, facing);
    float cos_i = dot(n, wi);
    if (cos_l <= 0.0 || cos_i <= 0.0)
        return 0;
    weight = l.radiant * (cos_i * cos_l / d2 / (M_PI * count));
    return 1;
}

#endif  // ECOAT_LIGHTS_H
