// ecoat_mapping.h — where a shading point lies on the coating's tiles
// (docs/native.md, "Filtering, mapping, settings"): the projection (the UV
// map's, or triplanar along one object axis), the surface's tangent frame,
// and the tile cell with Randomize Tiles. Tile coordinates are in tiles (one
// tile per unit, wrapping); the tangent frame (t, b, n) is the lookup's
// (ecoat_lookup.h). Helpers read their arguments only.
#ifndef ECOAT_MAPPING_H
#define ECOAT_MAPPING_H

// The projection of triplanar mapping (`mapping` 1): one of the three
// object axes, picked by `pick` in [0, 1) with the probability of its
// weight (|n_k|^4, renormalised over the axes that count), so that over a
// pixel's samples the projections blend as weighted. 0 for the UV map.
int ecoat_pick_projection(int mapping, normal object_normal, float pick)
{
    int proj = 0;
    if (mapping == 1) {
        vector on = normalize(object_normal);
        float weights[3] = {pow(fabs(on[0]), 4.0), pow(fabs(on[1]), 4.0), pow(fabs(on[2]), 4.0)};
        float total = 0.0, largest = max(weights[0], max(weights[1], weights[2]));
        for (int k = 0; k < 3; ++k) {
            if (weights[k] < 0.01 * largest)
                weights[k] = 0.0;
            total += weights[k];
        }
        float below = pick * total;
        proj = weights[0] > below ? 0 : weights[0] + weights[1] > below ? 1 : 2;
        if (weights[proj] <= 0.0)  // rounding at the top of the range
            proj = weights[1] > 0.0 ? 1 : 0;
    }
    return proj;
}

// The shading point in tiles (pu, pv) and the surface's direction along u
// (t_proj, world space, not yet orthogonal to N). UV: the map times tiles per
// UV times `scale` (1 / flake scale), along the UV map's tangent. Triplanar,
// along object axis `proj`: the tile's u and v on the other two axes,
// tile_mm millimetres per tile in world metres (the object's scale along
// each axis turns its units into metres), u flipped on the axis's negative
// side so that no face shows its tiles mirrored.
void ecoat_project(int mapping, int proj, point uv, float tiles_per_uv, float scale, point object_position,
                   normal object_normal, float tile_mm, vector tangent, output float pu, output float pv,
                   output vector t_proj)
{
    t_proj = tangent;
    pu = uv[0] * tiles_per_uv * scale;
    pv = uv[1] * tiles_per_uv * scale;
    if (mapping == 1) {
        int iu = proj == 0 ? 1 : 0;
        int iv = proj == 2 ? 1 : 2;
        vector axis_u = vector(iu == 0 ? 1.0 : 0.0, iu == 1 ? 1.0 : 0.0, iu == 2 ? 1.0 : 0.0);
        vector axis_v = vector(iv == 0 ? 1.0 : 0.0, iv == 1 ? 1.0 : 0.0, iv == 2 ? 1.0 : 0.0);
        float per_metre = 1000.0 / max(tile_mm, 1e-3) * scale;
        float flip = object_normal[proj] < 0.0 ? -1.0 : 1.0;  // no mirrored tiles
        vector world_u = transform("object", "world", axis_u);
        pu = flip * object_position[iu] * length(world_u) * per_metre;
        pv = object_position[iv] * length(transform("object", "world", axis_v)) * per_metre;
        t_proj = flip * world_u;
    }
}

// The tangent made orthogonal to n and unit, or any tangent where there is
// none (isotropic data does not depend on it).
vector ecoat_surface_tangent(vector t_proj, normal n)
{
    vector t = t_proj - dot(t_proj, n) * n;
    if (dot(t, t) < 1e-12)
        t = cross(n, fabs(n[0]) > 0.9 ? vector(0, 1, 0) : vector(1, 0, 0));
    return normalize(t);
}

// One of two neighbouring cells along an axis, for a position `f` in [0, 1)
// of its cell: itself, or within `band` of a border the neighbour across it,
// with the probability of a smoothstep that is 1/2 on the border (both sides
// agree there), picked by `r` in [0, 1). Over a pixel's samples the picks
// blend the cells without a seam; band = 0: itself only. -1, 0 or +1.
int ecoat_pick_cell(float f, float band, float r)
{
    if (band <= 0.0)
        return 0;
    if (f < band)
        return r < smoothstep(-band, band, f) ? 0 : -1;
    if (f > 1.0 - band)
        return r < smoothstep(-band, band, f - 1.0) ? 1 : 0;
    return 0;
}

// The tile coordinates (tile_u, tile_v) and the lookup's tangent frame
// (t, b) at the shading point (pu, pv) of surface tangent t_proj (unit,
// orthogonal to n). One tile per cell; with `randomize`, each cell turns its
// tile by a random half turn or none (its tangent frame with it) and shifts
// it, and within `blend_width` tiles of a border the neighbour across it is
// picked instead (pick_u, pick_v) with a probability rising to 1/2 at the
// border, so that over a pixel's samples there is no seam.
void ecoat_tile_cell(float pu, float pv, vector t_proj, normal n, int randomize, float blend_width,
                     float random_seed, float pick_u, float pick_v, output float tile_u, output float tile_v,
                     output vector t, output vector b)
{
    float cu = floor(pu), cv = floor(pv);
    tile_u = pu;
    tile_v = pv;
    t = t_proj;
    if (randomize) {
        cu += ecoat_pick_cell(pu - cu, blend_width, pick_u);
        cv += ecoat_pick_cell(pv - cv, blend_width, pick_v);
        point cell_id = point(cu, cv, random_seed);
        float r_turn = cellnoise(cell_id);
        float ou = cellnoise(cell_id + point(0, 0, 17.0));
        float ov = cellnoise(cell_id + point(0, 0, 31.0));
        // Half turns only: a quarter turn shows a tile's directional motifs
        // (a glint cluster's streak) crosswise to its neighbours', a
        // herringbone, and turns an anisotropic coating's grain.
        int turns = 2 * (int)floor(2.0 * r_turn);
        // Coordinates relative to the cell, turned, shifted.
        float lu = pu - cu, lv = pv - cv;
        for (int k = 0; k < turns; ++k) {
            float tmp = lu;
            lu = -lv;
            lv = tmp;
        }
        tile_u = lu + ou;
        tile_v = lv + ov;
        // A turned tile turns its tangent frame: -90 degrees per turn about
        // n (t_proj is orthogonal to n), exactly.
        vector across = cross(n, t_proj);
        t = turns == 0 ? t_proj : turns == 1 ? -across : turns == 2 ? -t_proj : across;
    }
    b = cross(n, t);
}

#endif  // ECOAT_MAPPING_H
