// ecoat_draws.h — the shading point's random numbers.
//
// OSL gives a shader no access to Cycles' own sample sequence, but each
// camera sample lands on its own P, so hashes of it draw numbers in [0, 1)
// that change from sample to sample. Helpers read their arguments only.
#ifndef ECOAT_DRAWS_H
#define ECOAT_DRAWS_H

// The draws one shading point makes, each its own hash of P.
struct EcoatDraws {
    float world_start;      // the start along the world's distribution
    float jitter_a;         // the jitter of the strata of lights with extent (the
    float jitter_b;         // same for every light: a light split in two is sampled as it was)
    float pick_projection;  // triplanar: which projection
    float pick_cell;        // Randomize Tiles: the cell across a border
    float pick_image;       // stochastic lookups: the start of the images' picks
    float pick_lobe;        // the fitted lobes' world draw: which lobe
    float lobe_a;           // and its half vector
    float lobe_b;
};

void ecoat_draws(point p, output EcoatDraws d)
{
    d.world_start = hashnoise(p * 7919.0);
    d.jitter_a = hashnoise(p * 7919.0 + point(17.0, 0, 0));
    d.jitter_b = hashnoise(p * 7919.0 + point(0, 31.0, 0));
    d.pick_projection = hashnoise(p * 7919.0 + point(0, 0, 43.0));
    d.pick_cell = hashnoise(p * 7919.0 + point(59.0, 0, 0));
    d.pick_image = hashnoise(p * 7919.0 + point(71.0, 0, 0));
    d.pick_lobe = hashnoise(p * 7919.0 + point(0, 0, 79.0));
    d.lobe_a = hashnoise(p * 7919.0 + point(83.0, 0, 0));
    d.lobe_b = hashnoise(p * 7919.0 + point(0, 89.0, 0));
}

#endif  // ECOAT_DRAWS_H
