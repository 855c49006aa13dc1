// ecoat_lookup.h — the paper's interpolation in OSL, mirroring
// plugin/src/lookup/lookup.cpp (DatasetEvaluator) for every half-difference
// representation. Angles in degrees; directions in world space, turned into
// the tangent frame (T, B, N) here. Tile coordinates (u, v) wrap; texel
// (x, y) has its centre at ((x + 0.5) / W, (y + 0.5) / H).
#ifndef ECOAT_LOOKUP_H
#define ECOAT_LOOKUP_H

//
// Every helper treats its arguments as read-only (OSL passes them by
// reference: a helper that changed one would change its caller's value).
// Axis kinds (ECOAT_AXIS_*), the page count and the BTF ring layout come from
// ecoat_contract.h, shared with the C++ side.
#include "ecoat_contract.h"

// Where a pack's data lie and how its grid is laid out: the shader fills it
// once per shading point from the pack's inputs.
struct EcoatGrid {
    string pages[ECOAT_MAX_ATLAS_PAGES];  // atlas pages (unused ones repeat page 0)
    int slots_per_page;
    int tile_width;
    int tile_height;
    int atlas_columns;
    int atlas_width;
    int atlas_height;
    int cells_width;
    int cells_height;
    string corners;  // per cell, the slots of its 2 x 2 corners (pack.h)
    // Axes in the order of the cell index: theta_h, theta_d, phi_d, phi_h.
    int kind[4];
    int count[4];
    float step[4];
    float phi_d_fixed;  // phi_d of grids that fix it, degrees
    float refraction_ior;  // > 1: the grid lies inside a clear coat of this index
    // BTF: 81 x 81 ring directions, cells x = camera, y = light direction.
    int btf;
    int specular;  // the specular fix's lobe is on
    float specular_k;
    color specular_color;
    float specular_alpha;
    // Footprint filtering (the pack's atlas_mip): gutters, each slot's mean,
    // the magnification filter, and the tile coordinates' derivatives over
    // the pixel at the shading point (set per tile cell).
    int gutter_x;
    int gutter_y;
    int mip;
    string means;
    int means_width;
    int means_height;
    string interp;  // "linear" or "smartcubic" (close-up magnification)
    float dudx;
    float dvdx;
    float dudy;
    float dvdy;
};

// 1 when the pack's atlas page 0, cell table and corner table exist (a
// .blend moved without its pack: 0).
int ecoat_pack_present(string atlas0, string cells, string corners)
{
    int atlas_exists = 0, cells_exist = 0, corners_exist = 0;
    gettextureinfo(atlas0, "exists", atlas_exists);
    gettextureinfo(cells, "exists", cells_exist);
    gettextureinfo(corners, "exists", corners_exist);
    return atlas_exists && cells_exist && corners_exist;
}

// Integer modulo that stays in [0, n) for negative i.
int ecoat_wrap(int i, int n)
{
    int r = i % n;
    return r < 0 ? r + n : r;
}

// The pixel's footprint on the tile, in texels: its larger axis.
float ecoat_footprint(EcoatGrid g)
{
    return max(hypot(g.dudx * g.tile_width, g.dvdx * g.tile_height),
               hypot(g.dudy * g.tile_width, g.dvdy * g.tile_height));
}

// A quarter of the tile, in texels: up to this footprint a lookup reads the
// tile itself (close up); from it on the tile blends into its mean.
float ecoat_near(EcoatGrid g)
{
    return 0.25 * min(g.tile_width, g.tile_height);
}

// How far a lookup of `footprint` texels has blended into the tile's mean:
// 0 close up, rising in log2 of the footprint to 1 at a whole tile.
float ecoat_to_mean(EcoatGrid g, float footprint)
{
    float near = ecoat_near(g);
    return footprint > near ? clamp(0.5 * log2(footprint / near), 0.0, 1.0) : 0.0;
}

// The tile of `slot` around (u, v), wrapping at its edges, filtered over
// the pixel's footprint (`footprint` texels, ecoat_footprint). Close up (a
// footprint under a quarter of the tile) it is one texture() read of the
// atlas, whose tiles sit inside gutters of their own wrapped edges: bilinear
// or smart-cubic when magnified, and with MIP-mapped packs filtered by
// OpenImageIO over the footprint. From a quarter of the tile to the whole
// tile it blends by `to_mean` (ecoat_to_mean, or 0 or 1 for a stochastic
// lookup's pick) into the slot's mean, which alone answers beyond: a distant
// tile converges instead of aliasing. The caller works out both once per
// lookup: they are the same for every image it reads.
color ecoat_spatial(EcoatGrid g, int slot, float u, float v, float footprint, float to_mean)
{
    color c = color(0);
    if (to_mean < 1.0) {
        int page = slot / g.slots_per_page;
        int local = slot - page * g.slots_per_page;
        int pitch_x = g.tile_width + 2 * g.gutter_x, pitch_y = g.tile_height + 2 * g.gutter_y;
        float x = (local % g.atlas_columns) * pitch_x + g.gutter_x + (u - floor(u)) * g.tile_width;
        float y = (local / g.atlas_columns) * pitch_y + g.gutter_y + (v - floor(v)) * g.tile_height;
        // The footprint as a circle of its larger axis (one trilinear probe,
        // where an ellipse takes several), in the page's [0, 1] coordinates,
        // kept within a quarter tile (inside the gutters at every level it uses).
        float width = g.mip ? min(footprint, ecoat_near(g)) : 0.0;
        c = texture(g.pages[page], x / g.atlas_width, y / g.atlas_height, width / g.atlas_width, 0, 0,
                    width / g.atlas_height, "interp", g.interp, "wrap", "clamp");
    }
    if (to_mean > 0.0) {
        color m = texture(g.means, (slot % g.means_width + 0.5) / g.means_width,
                          (slot / g.means_width + 0.5) / g.means_height, 0, 0, 0, 0, "interp", "closest",
                          "wrap", "clamp");
        c = mix(c, m, to_mean);
    }
    return c;
}

// R: the cell's slot (-1: not captured); G: the nearest captured slot.
// x = theta_h index, y = (theta_d, phi_d, phi_h) flattened.
color ecoat_cell(string cells, EcoatGrid g, int idx[4])
{
    int y = (idx[1] * g.count[2] + idx[2]) * g.count[3] + idx[3];
    return texture(cells, (idx[0] + 0.5) / g.cells_width, (y + 0.5) / g.cells_height, 0, 0, 0, 0,
                   "interp", "closest", "wrap", "clamp");
}

// The slots of the 2 x 2 cells from cell idx along the grid's first two
// varying axes (ecoat_corners.exr): lower-lower, upper-lower, lower-upper,
// upper-upper; -1 where not captured.
void ecoat_corner_slots(EcoatGrid g, int idx[4], output int slots[4])
{
    int y = (idx[1] * g.count[2] + idx[2]) * g.count[3] + idx[3];
    float a = 0.0;
    color c = texture(g.corners, (idx[0] + 0.5) / g.cells_width, (y + 0.5) / g.cells_height, 0, 0, 0, 0,
                      "interp", "closest", "wrap", "clamp", "alpha", a);
    slots[0] = (int)c[0];
    slots[1] = (int)c[1];
    slots[2] = (int)c[2];
    slots[3] = (int)a;
}

// Position along one axis: lower and upper neighbour, fraction, nearest.
void ecoat_locate(EcoatGrid g, int axis, float angle, output int lo, output int hi,
                  output float frac, output int nearest)
{
    int n = g.count[axis];
    int kind = g.kind[axis];
    lo = 0;
    hi = 0;
    frac = 0.0;
    nearest = 0;
    if (kind == ECOAT_AXIS_FIXED || n <= 1)
        return;
    float t = kind == ECOAT_AXIS_SQUARE_ROOT ? n * sqrt(max(angle, 0.0) / 90.0)
                                             : angle / g.step[axis];
    if (kind == ECOAT_AXIS_PERIODIC) {
        t = fmod(t, (float)n);
        if (t < 0.0)
            t += n;
        lo = ecoat_wrap((int)floor(t), n);
        hi = ecoat_wrap(lo + 1, n);
        frac = t - floor(t);
        nearest = ecoat_wrap((int)floor(t + 0.5), n);
        return;
    }
    t = clamp(t, 0.0, (float)(n - 1));
    lo = min((int)floor(t), n - 2);
    hi = lo + 1;
    frac = t - lo;
    nearest = (int)floor(t + 0.5);
}

// Snell refraction from above into a layer of index `ior` with normal n (both
// directions point away from the surface), as ecoat::refract_into.
vector ecoat_refract_into(vector w, normal n, float ior)
{
    vector tangential = (w - dot(w, n) * n) / ior;
    return normalize(tangential + sqrt(max(0.0, 1.0 - dot(tangential, tangential))) * n);
}

// Wraps degrees into [0, 360).
float ecoat_wrap_degrees(float a)
{
    float r = fmod(a, 360.0);
    return r < 0.0 ? r + 360.0 : r;
}

// Folds phi_d into [0, 90]: reciprocity (+180) and bilateral symmetry (180 - phi_d).
float ecoat_fold_phi_d(float phi_d)
{
    float p = fmod(ecoat_wrap_degrees(phi_d), 180.0);
    return p > 90.0 ? 180.0 - p : p;
}

// Half-difference angles (degrees) of wi, wv in the frame (t, b, n).
void ecoat_half_diff(vector wi, vector wv, vector t, vector b, normal n, output float theta_h,
                     output float phi_h, output float theta_d, output float phi_d)
{
    vector h = normalize(wi + wv);
    vector hl = vector(dot(h, t), dot(h, b), dot(h, n));
    vector il = vector(dot(wi, t), dot(wi, b), dot(wi, n));
    theta_h = acos(clamp(hl[2], -1.0, 1.0));
    // With H on the normal only phi_h + phi_d is defined; phi_h is then 0
    // (ecoat_lookup adjusts it for the anisotropic grids).
    float rho = hypot(hl[0], hl[1]);
    float ph = rho < 1e-9 ? 0.0 : atan2(hl[1], hl[0]);
    // D = Ry(-theta_h) Rz(-phi_h) wi
    float cz = cos(-ph), sz = sin(-ph);
    vector r1 = vector(cz * il[0] - sz * il[1], sz * il[0] + cz * il[1], il[2]);
    float cy = cos(-theta_h), sy = sin(-theta_h);
    vector d = vector(cy * r1[0] + sy * r1[2], r1[1], -sy * r1[0] + cy * r1[2]);
    theta_d = degrees(acos(clamp(d[2], -1.0, 1.0)));
    float drho = hypot(d[0], d[1]);
    phi_d = ecoat_wrap_degrees(drho < 1e-12 ? 0.0 : degrees(atan2(d[1], d[0])));
    phi_h = ecoat_wrap_degrees(degrees(ph));
    theta_h = degrees(theta_h);
}

// --- BTF (plugin/src/lookup/btf.cpp) ---------------------------------------------

// 1 when ring direction k at squared distance d2 ranks before direction j at
// e2: nearer, or as near with the lower index (the C++ search's order).
int ecoat_btf_before(float d2, int k, float e2, int j)
{
    return d2 < e2 || (d2 == e2 && k < j);
}

// The 3 ring directions closest to a local direction and their barycentric
// weights, negative ones clamped and the rest renormalised; closeness is
// measured in the azimuthal equidistant plane (theta (cos phi, sin phi),
// degrees), ties to the lower index, as plugin/src/lookup/btf.cpp's search over
// all 81. Here rings are visited from the query's radius outwards and each
// from the query's azimuth outwards, and a ring or a side of one stops where
// it cannot come nearer than the third found: a dozen points instead of 81.
void ecoat_btf_neighbours(vector wl, output int idx[3], output float wt[3])
{
    float theta = min(degrees(acos(clamp(wl[2], -1.0, 1.0))), 90.0);
    float rho = hypot(wl[0], wl[1]);
    float phi = rho < 1e-12 ? 0.0 : atan2(wl[1], wl[0]);
    float qx = theta * cos(phi), qy = theta * sin(phi);
    int counts[ECOAT_BTF_RINGS] = ECOAT_BTF_RING_AZIMUTHS;
    float dist[3] = {1e30, 1e30, 1e30};
    float px[3] = {0, 0, 0}, py[3] = {0, 0, 0};
    idx[0] = 0;
    idx[1] = 0;
    idx[2] = 0;
    int nearest_ring = clamp((int)floor(theta / ECOAT_BTF_RING_STEP_DEG + 0.5), 0, ECOAT_BTF_RINGS - 1);
    for (int step = 0; step < 2 * ECOAT_BTF_RINGS; ++step) {
        int ring = step % 2 == 0 ? nearest_ring + step / 2 : nearest_ring - (step + 1) / 2;
        if (ring < 0 || ring >= ECOAT_BTF_RINGS)
            continue;
        float radius = ECOAT_BTF_RING_STEP_DEG * ring;
        if ((radius - theta) * (radius - theta) > dist[2])
            continue;  // every point of the ring is farther than the third
        int start = 0;
        for (int r = 0; r < ring; ++r)
            start += counts[r];
        int n = counts[ring];
        float spacing = 2.0 * M_PI / n;
        int centre = (int)floor((phi < 0.0 ? phi + 2.0 * M_PI : phi) / spacing + 0.5);
        int open_up = 1, open_down = 1;  // the sides of the ring still worth walking
        for (int m = 0; m < n && (open_up || open_down); ++m) {
            int up = m % 2 == 0;
            if ((up && !open_up) || (!up && !open_down))
                continue;
            int j = ecoat_wrap(up ? centre + m / 2 : centre - (m + 1) / 2, n);
            float angle = radians(360.0 * j / n);
            float x = radius * cos(angle), y = radius * sin(angle);
            float d2 = (x - qx) * (x - qx) + (y - qy) * (y - qy);
            int k = start + j;
            if (d2 > dist[2]) {
                // Farther along this side is farther still (distance grows
                // with the azimuth's offset up to half a turn).
                if (up)
                    open_up = 0;
                else
                    open_down = 0;
                continue;
            }
            if (ecoat_btf_before(d2, k, dist[0], idx[0])) {
                dist[2] = dist[1]; idx[2] = idx[1]; px[2] = px[1]; py[2] = py[1];
                dist[1] = dist[0]; idx[1] = idx[0]; px[1] = px[0]; py[1] = py[0];
                dist[0] = d2; idx[0] = k; px[0] = x; py[0] = y;
            } else if (ecoat_btf_before(d2, k, dist[1], idx[1])) {
                dist[2] = dist[1]; idx[2] = idx[1]; px[2] = px[1]; py[2] = py[1];
                dist[1] = d2; idx[1] = k; px[1] = x; py[1] = y;
            } else if (ecoat_btf_before(d2, k, dist[2], idx[2])) {
                dist[2] = d2; idx[2] = k; px[2] = x; py[2] = y;
            }
        }
    }
    float ax = px[0], ay = py[0], bx = px[1], by = py[1], cx = px[2], cy = py[2];
    float det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy);
    if (fabs(det) < 1e-9) {
        wt[0] = 1.0;
        wt[1] = 0.0;
        wt[2] = 0.0;
        return;
    }
    float wa = ((by - cy) * (qx - cx) + (cx - bx) * (qy - cy)) / det;
    float wb = ((cy - ay) * (qx - cx) + (ax - cx) * (qy - cy)) / det;
    wt[0] = max(wa, 0.0);
    wt[1] = max(wb, 0.0);
    wt[2] = max(1.0 - wa - wb, 0.0);
    float sum = wt[0] + wt[1] + wt[2];
    if (sum <= 0.0) {
        wt[0] = 1.0;
        wt[1] = 0.0;
        wt[2] = 0.0;
        return;
    }
    wt[0] /= sum;
    wt[1] /= sum;
    wt[2] /= sum;
}

// The ring direction opposite direction k in azimuth, on its ring (as
// ecoat::btf_mirror; the normal is its own).
int ecoat_btf_mirror(int k)
{
    int counts[ECOAT_BTF_RINGS] = ECOAT_BTF_RING_AZIMUTHS;
    int start = 0;
    for (int ring = 0; ring < ECOAT_BTF_RINGS; ++ring) {
        if (k < start + counts[ring])
            return start + (k - start + counts[ring] / 2) % counts[ring];
        start += counts[ring];
    }
    return k;
}

// The lobe of the specular fix: k mix(c_s, 1, w) max(0, R.V)^alpha,
// w = (1 - max(0, H.V))^5, R the mirror of wi (local directions).
color ecoat_specular_lobe(EcoatGrid g, vector wl, vector vl)
{
    if (!g.specular || g.specular_k <= 0.0)
        return color(0);
    vector r = vector(-wl[0], -wl[1], wl[2]);
    float rv = max(0.0, dot(r, vl));
    if (rv <= 0.0)
        return color(0);
    vector h = normalize(wl + vl);
    float w = pow(1.0 - max(0.0, dot(h, vl)), 5.0);
    return g.specular_k * mix(g.specular_color, color(1), w) * pow(rv, g.specular_alpha);
}

// One of three neighbours, picked by `r` in [0, 1) with the probability of
// its weight (weights summing to 1); `r` is rescaled to [0, 1) within the
// pick, so that it can pick again.
int ecoat_pick3(float wt[3], output float r)
{
    int j = r < wt[0] ? 0 : r < wt[0] + wt[1] ? 1 : 2;
    float below = j == 0 ? 0.0 : j == 1 ? wt[0] : wt[0] + wt[1];
    r = wt[j] > 0.0 ? clamp((r - below) / wt[j], 0.0, 0.99999994) : 0.5;
    return j;
}

// The interpolated BRDF (1/sr) of a pack, as DatasetEvaluator::evaluate:
// wi towards the light and wv towards the camera (unit, world space, both
// above the surface), (t, b, n) the orthonormal tangent frame, (u, v) the tile
// position (wrapping), `cells` the pack's cell table. Reads its arguments only.
// With `pick` in [0, 1), where the footprint spans a quarter tile or more
// (anywhere with `close_up_too`), the interpolation is stochastic: one corner, each
// axis's upper neighbour picked with the probability of its fraction (a BTF:
// one light and one camera neighbour, with the probability of their
// barycentric weights), so that the mean over a pixel's samples is the
// interpolation, from one image's reads instead of 2^k, and in the blend band
// the tile or its mean. A picked corner that was not captured falls back to
// the interpolation over the captured ones, which keeps that mean. pick < 0:
// the interpolation itself.
color ecoat_lookup(vector wi_world, vector wv_world, vector t, vector b, normal n, float u, float v,
                   string cells, EcoatGrid g, float pick, int close_up_too)
{
    // The images to read and their weights: gathered first, read at one
    // place below (OSL inlines every call, so each call is code to compile).
    int slots[16];
    float weights[16];
    int found = 0;
    float r = pick;  // rescaled within each pick, uniform in [0, 1) again after it
    // Close up (a footprint under a quarter tile) every image is read: their
    // flakes glint in different places, and picking one was noise that cost
    // more samples than the reads it saved (the BTF's crop RMSE at 16
    // samples rose from 0.081 to 0.137). Farther, filtered towards the mean,
    // neighbouring images agree and one is picked.
    float footprint = ecoat_footprint(g);
    if (r >= 0.0 && !close_up_too && footprint < ecoat_near(g))
        r = -1.0;
    color lobe = color(0);
    if (g.btf) {
        vector wl = vector(dot(wi_world, t), dot(wi_world, b), dot(wi_world, n));
        vector vl = vector(dot(wv_world, t), dot(wv_world, b), dot(wv_world, n));
        int li[3], lv[3];
        float wi3[3], wv3[3];
        ecoat_btf_neighbours(wl, li, wi3);
        ecoat_btf_neighbours(vl, lv, wv3);
        // Stochastic: one light and one camera neighbour.
        int j_lo = 0, j_hi = 3, k_lo = 0, k_hi = 3;
        if (r >= 0.0) {
            j_lo = ecoat_pick3(wi3, r);
            k_lo = ecoat_pick3(wv3, r);
            j_hi = j_lo + 1;
            k_hi = k_lo + 1;
        }
        for (int j = j_lo; j < j_hi; ++j)
            for (int k = k_lo; k < k_hi; ++k) {
                float w = r >= 0.0 ? 1.0 : wi3[j] * wv3[k];
                if (w <= 0.0)
                    continue;
                // A BTF's slot is light x 81 + camera (plugin/src/dataset/plan.cpp);
                // only the specular fix shows another image, at each light's
                // mirror direction, and the cell table says which.
                int slot = li[j] * ECOAT_BTF_DIRECTIONS + lv[k];
                if (g.specular && lv[k] == ecoat_btf_mirror(li[j])) {
                    color cell = texture(cells, (lv[k] + 0.5) / g.cells_width, (li[j] + 0.5) / g.cells_height, 0,
                                         0, 0, 0, "interp", "closest", "wrap", "clamp");
                    slot = (int)cell[0];
                }
                slots[found] = slot;
                weights[found] = w;
                found += 1;
            }
        lobe = ecoat_specular_lobe(g, wl, vl);
    } else {
        vector wi = wi_world;
        vector wv = wv_world;
        if (g.refraction_ior > 1.0) {
            // The grid lies inside the clear coat: index with the refracted
            // directions (copies: the caller's directions stay as they are).
            wi = ecoat_refract_into(wi_world, n, g.refraction_ior);
            wv = ecoat_refract_into(wv_world, n, g.refraction_ior);
        }
        float angle[4];
        ecoat_half_diff(wi, wv, t, b, n, angle[0], angle[3], angle[1], angle[2]);
        // With H on the normal, a grid that fixes phi_d and varies phi_h keeps
        // the fixed phi_d and gives the pair's rotation about N to phi_h (as
        // DatasetEvaluator::evaluate does).
        vector h = normalize(wi + wv);
        if (hypot(dot(h, t), dot(h, b)) < 1e-9 && g.kind[2] == ECOAT_AXIS_FIXED &&
            g.kind[3] != ECOAT_AXIS_FIXED) {
            float wi_t = dot(wi, t), wi_b = dot(wi, b);
            angle[2] = g.phi_d_fixed;
            // wi on the normal too (wi = wv = N): one configuration; phi_h = 0.
            angle[3] = hypot(wi_t, wi_b) < 1e-9 ? 0.0
                                                : ecoat_wrap_degrees(degrees(atan2(wi_b, wi_t)) - g.phi_d_fixed);
        }
        angle[2] = ecoat_fold_phi_d(angle[2]);

        int lo[4], hi[4], nearest[4];
        float frac[4];
        for (int k = 0; k < 4; ++k)
            ecoat_locate(g, k, angle[k], lo[k], hi[k], frac[k], nearest[k]);
        // Stochastic: the corner whose bit k says axis k's upper neighbour.
        int picked = -1;
        if (r >= 0.0) {
            picked = 0;
            for (int k = 0; k < 4; ++k) {
                if (g.count[k] == 1)
                    continue;
                if (r < frac[k]) {
                    picked += 1 << k;
                    r = r / frac[k];
                } else {
                    r = (r - frac[k]) / (1.0 - frac[k]);
                }
                r = clamp(r, 0.0, 0.99999994);
            }
        }
        // The grid's first two varying axes: pass 1 reads their 2 x 2
        // corners at once (ecoat_corner_slots).
        int a0 = -1, a1 = -1;
        for (int k = 3; k >= 0; --k)
            if (g.count[k] > 1) {
                a1 = a0;
                a0 = k;
            }
        // Pass 0: the picked corner. Pass 1: the 2^k corners over captured
        // cells only, renormalised. Pass 2: where none is captured, the
        // nearest captured cell.
        for (int pass = picked >= 0 ? 0 : 1; pass < 3 && found == 0; ++pass)
            for (int corner = 0; corner < (pass == 1 ? 16 : 1); ++corner) {
                int code = pass == 0 ? picked : corner;
                float w = 1.0;
                int idx[4];
                int skip = 0;
                for (int k = 0; k < 4; ++k) {
                    int upper = (code >> k) & 1;
                    if (pass == 2) {
                        idx[k] = nearest[k];
                    } else if (g.count[k] == 1 || (pass == 1 && (k == a0 || k == a1))) {
                        // A fixed axis has no upper neighbour; pass 1 takes
                        // the first two varying axes' upper ones from the
                        // corner table.
                        if (upper)
                            skip = 1;
                        idx[k] = g.count[k] == 1 ? 0 : lo[k];
                    } else {
                        idx[k] = upper ? hi[k] : lo[k];
                        w *= upper ? frac[k] : 1.0 - frac[k];
                    }
                }
                if (skip || (pass == 1 && w <= 0.0))
                    continue;
                if (pass == 1) {
                    int four[4];
                    ecoat_corner_slots(g, idx, four);
                    for (int q = 0; q < 4; ++q) {
                        float wq = w;
                        if (a0 >= 0)
                            wq *= (q & 1) ? frac[a0] : 1.0 - frac[a0];
                        else if (q & 1)
                            wq = 0.0;
                        if (a1 >= 0)
                            wq *= (q & 2) ? frac[a1] : 1.0 - frac[a1];
                        else if (q & 2)
                            wq = 0.0;
                        if (wq <= 0.0 || four[q] < 0)
                            continue;
                        slots[found] = four[q];
                        weights[found] = wq;
                        found += 1;
                    }
                    continue;
                }
                color cell = ecoat_cell(cells, g, idx);
                int slot = (int)cell[pass == 2 ? 1 : 0];
                if (slot < 0)
                    continue;
                slots[found] = slot;
                weights[found] = 1.0;
                found += 1;
            }
    }
    // Stochastic in the blend band too: the mean alone with the blend's
    // weight, else the tile alone, one read either way.
    float to_mean = ecoat_to_mean(g, footprint);
    if (r >= 0.0 && to_mean > 0.0 && to_mean < 1.0)
        to_mean = r < to_mean ? 1.0 : 0.0;
    color acc = color(0);
    float wsum = 0.0;
    for (int j = 0; j < found; ++j) {
        acc += weights[j] * ecoat_spatial(g, slots[j], u, v, footprint, to_mean);
        wsum += weights[j];
    }
    return (wsum > 0.0 ? acc / wsum : acc) + lobe;
}

#endif  // ECOAT_LOOKUP_H
