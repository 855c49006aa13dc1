// ecoat_direct.h — the shader's emission: the data minus the fitted
// closures, over every sample of every lamp and over the world's light, each
// tested with its shadow ray (docs/measured.md, "How the light splits").
// Other surfaces see the coating through its fitted closures only: the
// residual's glints, seen by a floor's bounce rays, are fireflies Cycles
// never aims at.
//
// The world's light comes from two kinds of draws, weighted by multiple
// importance sampling (ecoat_world.h): `world_samples` entries of the table,
// drawn where the world is bright, and, with the world's map, one direction
// drawn from the fitted glossy and coat lobes. Without the lobe draw, a
// table entry landing in the lobe of a texel darker than the fit gave a large
// negative sample (the data minus the fit), which the closures' own world
// light, sampled by Cycles independently, did not cancel: black specks.
//
// One loop runs over every lamp sample, world draw and lobe draw, with one
// call of the lookup (OSL inlines every call: each is code to compile).
// Helpers read their arguments only.

#ifndef ECOAT_DIRECT_H
#define ECOAT_DIRECT_H
#include "ecoat_contract.h"
#include "ecoat_lookup.h"
#include "ecoat_lights.h"
#include "ecoat_fit.h"
#include "ecoat_world.h"
#include "ecoat_draws.h"

// What the emission carries of a direction pair: the data minus the fitted
// closures (negative where the closures give more than the data, which the
// pack's lower-envelope fit keeps rare). The shading point's sum over its
// lamp and world samples is clamped at zero, not each sample: a sample clamp
// would keep every interpolation error above the fit and drop those below
// (a bias, docs/measured.md), while negative samples within one sum cancel.
color ecoat_residual(vector wi, vector wv, vector t, vector b, normal n, float u, float v, string cells,
                     EcoatGrid g, EcoatFit fit, float pick, int close_up_too)
{
    return ecoat_lookup(wi, wv, t, b, n, u, v, cells, g, pick, close_up_too) - ecoat_fit_brdf(fit, wi, wv, n);
}

// The lights as the arguments of ecoat_direct, and as its call's: each
// light its own EcoatLight (ecoat_coating.osl's light_0 .. light_7).
#define ECOAT_LIGHTS_DECLARED                                                                            \
    EcoatLight light_0, EcoatLight light_1, EcoatLight light_2, EcoatLight light_3, EcoatLight light_4, \
        EcoatLight light_5, EcoatLight light_6, EcoatLight light_7
#define ECOAT_LIGHTS light_0, light_1, light_2, light_3, light_4, light_5, light_6, light_7

// Light i's sample count, and its sample s: each light its own call, so
// that the optimiser keeps only the code of the light's own type (a light
// that is off: none). Its type is a constant when Cycles optimises the
// shader (a driver), so the test folds.
#define ECOAT_LIGHT_COUNT(i) \
    counts[i] = light_##i.type == ECOAT_LIGHT_OFF ? 0 : ecoat_light_sample_count(light_##i, p, light_strata);
#define ECOAT_LIGHT_SAMPLE(i)                                                                            \
    else if (light_##i.type != ECOAT_LIGHT_OFF && light == i) live = ecoat_light_sample(                 \
        light_##i, p, n, counts[i], k - first, draws.jitter_a, draws.jitter_b, wi, dist, weight);

// The emission's sum at shading point p (geometric normal ng, shading
// normal n, camera direction wv) at tile coordinates (u, v) in the frame
// (t, b, n): the residual of every lamp sample (`light_strata` per light
// with extent), `world_samples` of the world table's entries (none without
// a table) and, with the world's map, one draw from the fitted lobes, each
// times its weight and its shadow ray. Not yet clamped (the caller clamps
// the sum).
color ecoat_direct(ECOAT_LIGHTS_DECLARED, EcoatGrid grid, EcoatFit fit, EcoatDraws draws, point p, normal ng,
                   normal n, vector wv, vector t, vector b, float u, float v, string cells, int light_strata,
                   string world_table, string world_map, vector world_rotation, int world_samples,
                   int stochastic_lookups)
{
    color direct = color(0);
    int counts[ECOAT_MAX_LIGHTS];
    int lamp_samples = 0;
    ECOAT_LIGHT_COUNT(0)
    ECOAT_LIGHT_COUNT(1)
    ECOAT_LIGHT_COUNT(2)
    ECOAT_LIGHT_COUNT(3)
    ECOAT_LIGHT_COUNT(4)
    ECOAT_LIGHT_COUNT(5)
    ECOAT_LIGHT_COUNT(6)
    ECOAT_LIGHT_COUNT(7)
    for (int i = 0; i < ECOAT_MAX_LIGHTS; ++i)
        lamp_samples += counts[i];
    int has_world = 0, has_map = 0;
    if (world_table != "")
        gettextureinfo(world_table, "exists", has_world);
    if (has_world && world_map != "")
        gettextureinfo(world_map, "exists", has_map);
    int world_count = has_world ? max(world_samples, 1) : 0;  // Cycles does not enforce [[min]]
    float lobes = 0.0, share = 0.0;
    if (has_map)
        share = ecoat_lobe_share(fit, wv, n, lobes);
    int lobe_count = lobes > 0.0 ? 1 : 0;
    int light = 0, first = 0;  // the lamp of sample k, and its first sample
    for (int k = 0; k < lamp_samples + world_count + lobe_count; ++k) {
        vector wi;
        float dist = 1e7;
        color weight = color(0);
        int live = 0;
        if (k < lamp_samples) {
            while (k >= first + counts[light]) {
                first += counts[light];
                light += 1;
            }
            if (0) {
            }  // the head of the chain of each light's own call
            ECOAT_LIGHT_SAMPLE(0)
            ECOAT_LIGHT_SAMPLE(1)
            ECOAT_LIGHT_SAMPLE(2)
            ECOAT_LIGHT_SAMPLE(3)
            ECOAT_LIGHT_SAMPLE(4)
            ECOAT_LIGHT_SAMPLE(5)
            ECOAT_LIGHT_SAMPLE(6)
            ECOAT_LIGHT_SAMPLE(7)
        } else {
            live = ecoat_world_draw(world_table, world_map, world_rotation, world_count, lobe_count,
                                    k - lamp_samples, draws.world_start, fit, share, wv, t, b, n, draws.pick_lobe,
                                    draws.lobe_a, draws.lobe_b, wi, weight);
        }
        // Each sample its own pick of the images: the golden ratio's
        // sequence from the shading point's random start. The world's
        // draws pick close up too: their directions are random draws
        // already, and one image instead of all costs no more at equal
        // noise and less time a frame (docs/blender.md, Stochastic Lookups).
        float pick = stochastic_lookups ? fmod(draws.pick_image + k * 0.61803398875, 1.0) : -1.0;
        // A sample's weight that is NaN or infinite (a pdf of zero) counts
        // as no light: 0, not NaN, and so is their product.
        if (live && ecoat_visible(p, ng, wi, dist) != 0.0)
            direct += ecoat_finite(ecoat_residual(wi, wv, t, b, n, u, v, cells, grid, fit, pick, k >= lamp_samples) *
                                   ecoat_nonnegative(weight));
    }
    return direct;
}

#endif  // ECOAT_DIRECT_H
