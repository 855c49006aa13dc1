// ecoat_world.h — the world's light for the shader's emission
// (docs/measured.md, "How the light splits"): the light table `ecoat world`
// draws from the world's radiance, the world's map beside it, and the
// fitted lobes' draw, weighted against each other by multiple importance
// sampling. Directions are unit, world space, pointing away from the
// surface. Helpers read their arguments only.

#ifndef ECOAT_WORLD_H
#define ECOAT_WORLD_H
#include "ecoat_contract.h"
#include "ecoat_lights.h"
#include "ecoat_fit.h"

// Sample k of the `count` the world's light table gives a shading point:
// entries spread evenly along the world's distribution from a random start,
// each its unit direction wi and its weight, cos_i times its radiance over
// pdf over the count. 0 for an entry below the surface.
int ecoat_world_sample(string table, int count, float start, int k, normal n, output vector wi,
                       output color weight)
{
    int side = ECOAT_WORLD_TABLE_SIDE, entries = ECOAT_WORLD_TABLE_SIDE * ECOAT_WORLD_TABLE_SIDE;
    int e = ((int)floor((start + k) / count * entries)) % entries;
    float s = (e % side + 0.5) / side;
    wi = (vector)texture(table, s, (e / side + 0.5) / (2 * side), 0, 0, 0, 0, "interp", "closest", "wrap",
                         "clamp");
    weight = color(0);
    float cos_i = dot(n, wi);
    if (cos_i <= 0.0)
        return 0;
    weight = texture(table, s, (side + e / side + 0.5) / (2 * side), 0, 0, 0, 0, "interp", "closest", "wrap",
                     "clamp") *
             (cos_i / count);
    return 1;
}

// The world's map (`ecoat world --map`, in the image's own directions) for
// world direction wi, turned by the world's Mapping rotation first (R wi,
// ecoat_lights.h's Euler XYZ): its radiance, and the pdf (1/sr) with which
// the light table draws wi.
float ecoat_world_map(string map, vector rotation, vector wi, output color radiance)
{
    vector d = ecoat_euler_xyz(wi, rotation);
    float pdf = 0.0;
    radiance = texture(map, 0.5 - atan2(d[1], d[0]) / M_2PI, acos(clamp(d[2], -1.0, 1.0)) / M_PI, 0, 0, 0, 0,
                       "alpha", pdf, "interp", "closest", "swrap", "periodic", "twrap", "clamp");
    return pdf;
}

// World draw k of a shading point (k from 0): the table's entries first
// (`world_count` of them), then, where `lobe_count` is 1, the fitted lobes'
// draw (ecoat_lobe_sample, `share` from ecoat_lobe_share). With the map
// both are weighted by the balance heuristic, each direction by its pdf
// under both (one place: each call is code to compile). Its direction wi
// and weight; 0 where it gives no light.
int ecoat_world_draw(string table, string map, vector rotation, int world_count, int lobe_count, int k,
                     float start, EcoatFit fit, float share, vector wv, vector t, vector b, normal n,
                     float pick_lobe, float lobe_a, float lobe_b, output vector wi, output color weight)
{
    int live = 0;
    int from_table = k < world_count;
    if (from_table)
        live = ecoat_world_sample(table, world_count, start, k, n, wi, weight);
    else
        live = ecoat_lobe_sample(fit, share, wv, t, b, n, pick_lobe, lobe_a, lobe_b, wi);
    if (live && lobe_count) {
        color radiance;
        float table_pdf = world_count * ecoat_world_map(map, rotation, wi, radiance);
        float both = table_pdf + ecoat_lobe_pdf(fit, share, wi, wv, n);
        weight = from_table ? weight * (table_pdf / both) : radiance * (dot(n, wi) / both);
    }
    return live;
}

#endif  // ECOAT_WORLD_H
