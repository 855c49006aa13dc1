// ecoat_mapping.h — where a shading point lies on the coating's tiles
// (docs/native.md, "Filtering, mapping, settings"): the projection (the UV
// map's, or triplanar along one object axis), the surface's tangent frame,
// and the tile cell with Randomize Tiles. Tile coordinates are in tiles (one
// tile per unit, wrapping); the tangent frame (t, b, n) is the lookup's
// (ecoat_lookup.h). Helpers read their arguments only.
#ifndef ECOAT_MAPPING_H
#define ECOAT_MAPPING_H
#include "ecoat_contract.h"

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

// Randomize Tiles' cells: the Voronoi cells of one point jittered in each
// square of a lattice of ECOAT_RANDOM_CELLS_PER_TILE squares per tile (an
// irregular layout, cells of about that size, so that no cell lattice shows
// and no cell holds a whole tile). For the shading point (pu, pv) in tiles:
// the nearest point c1 and the next nearest c2 (in tiles) with the lattice
// square each belongs to (id1, id2, for the cell's draws), and the distance
// from (pu, pv) to the border between the two cells, in tiles. The nearest
// points are searched among the 3 x 3 squares around, as Blender's Voronoi
// Texture searches them.
void ecoat_random_cells(float pu, float pv, output point c1, output point id1, output point c2, output point id2,
                        output float border)
{
    float k = ECOAT_RANDOM_CELLS_PER_TILE;
    float x = pu * k, y = pv * k;
    float ix = floor(x), iy = floor(y);
    float d1 = 1e30, d2 = 1e30;
    c1 = point(0);
    c2 = point(0);
    id1 = point(0);
    id2 = point(0);
    for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
            point square = point(ix + dx, iy + dy, 0.0);
            vector jitter = cellnoise(square);
            point f = point(square[0] + jitter[0], square[1] + jitter[1], 0.0);
            float d = (f[0] - x) * (f[0] - x) + (f[1] - y) * (f[1] - y);
            if (d < d1) {
                d2 = d1;
                c2 = c1;
                id2 = id1;
                d1 = d;
                c1 = f;
                id1 = square;
            } else if (d < d2) {
                d2 = d;
                c2 = f;
                id2 = square;
            }
        }
    }
    // The border is the bisector of c1 and c2: (d2 - d1) / (2 |c2 - c1|) from it.
    border = (d2 - d1) / max(2.0 * distance(c1, c2), 1e-9) / k;
    c1 /= k;
    c2 /= k;
}

// The tile coordinates (tile_u, tile_v) and the lookup's tangent frame
// (t, b) at the shading point (pu, pv) of surface tangent t_proj (unit,
// orthogonal to n). Without `randomize` the tiles repeat as they are. With
// it, each cell of ecoat_random_cells shows the tile turned about the cell's
// point and shifted by a random (u, v), so that far away the cells still
// average to the tile's mean; within `blend_width` tiles of a border the cell
// across it is picked instead (by `pick` in [0, 1)) with a probability rising
// to 1/2 at the border, so that over a pixel's samples there is no seam.
// The turn is what the data allow (docs/measured.md, Randomize Tiles):
// - data without azimuths (`azimuthal` 0: isotropic, bivariate isotropic,
//   looked up by theta_h, theta_d and phi_d, which no turn or mirror of the
//   tangent frame changes): any angle, and a mirror image (v -> -v) in half
//   the cells, so that the tile's own motifs point every way;
// - data with azimuths (BTF, anisotropic: phi_h, or the ring directions, in
//   the tangent frame): a half turn or none, the tangent frame turned with the
//   tile, which keeps a grain at any angle (a quarter turn crossed it, a mirror
//   keeps it only along u or v).
// Drawn from one number r: the mirror from floor(2 r), the angle from the
// rest of it (2 pi frac(2 r)), or the half turn from floor(2 r).
void ecoat_tile_cell(float pu, float pv, vector t_proj, normal n, int randomize, int azimuthal, float blend_width,
                     float random_seed, float pick, output float tile_u, output float tile_v, output vector t,
                     output vector b)
{
    tile_u = pu;
    tile_v = pv;
    t = t_proj;
    b = cross(n, t_proj);
    if (!randomize)
        return;
    point c1, id1, c2, id2;
    float border;
    ecoat_random_cells(pu, pv, c1, id1, c2, id2, border);
    int across = blend_width > 0.0 && pick >= smoothstep(-blend_width, blend_width, border);
    point centre = across ? c2 : c1, id = across ? id2 : id1;
    // The cell's draws (r, shift u, shift v), by its square and the seed.
    vector draw = cellnoise(point(id[0], id[1], random_seed), 1.0);
    float half = floor(2.0 * draw[0]);
    float cos_a = half > 0.0 ? -1.0 : 1.0, sin_a = 0.0;  // a half turn, exactly
    float mirror = 1.0;
    if (!azimuthal) {
        float angle = M_2PI * (2.0 * draw[0] - half);
        cos_a = cos(angle);
        sin_a = sin(angle);
        mirror = half > 0.0 ? -1.0 : 1.0;
    }
    // (tile_u, tile_v) = M R(angle) (p - centre) + shift, M = diag(1, mirror).
    float lu = pu - centre[0], lv = pv - centre[1];
    tile_u = cos_a * lu - sin_a * lv + draw[1];
    tile_v = mirror * (sin_a * lu + cos_a * lv) + draw[2];
    // The frame whose components of a direction are its tile components:
    // dot(w, t) = [M R w]_u, dot(w, b) = [M R w]_v (left-handed where mirrored).
    vector side = cross(n, t_proj);
    t = cos_a * t_proj - sin_a * side;
    b = mirror * (sin_a * t_proj + cos_a * side);
}

#endif  // ECOAT_MAPPING_H
