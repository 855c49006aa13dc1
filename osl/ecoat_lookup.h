// ecoat_lookup.h — the paper's interpolation in OSL, mirroring
// plugin/src/lookup.cpp (DatasetEvaluator) for the bivariate representations
// indexed by theta_h and theta_d. Angles in degrees; tile coordinates (u, v)
// wrap, texel (x, y) has its centre at ((x + 0.5) / W, (y + 0.5) / H).

struct EcoatGrid {
    int tile_width;
    int tile_height;
    int atlas_columns;
    int atlas_width;
    int atlas_height;
    int theta_h_count;
    int theta_h_square_root;
    float theta_h_step;
    int theta_d_count;
    float theta_d_step;
    int cells_width;
    int cells_height;
};

// Integer modulo that stays in [0, n) for negative i.
int ecoat_wrap(int i, int n)
{
    int r = i % n;
    return r < 0 ? r + n : r;
}

// One texel of one tile, exactly (no filtering).
color ecoat_texel(string atlas, EcoatGrid g, int slot, int x, int y)
{
    int ax = (slot % g.atlas_columns) * g.tile_width + x;
    int ay = (slot / g.atlas_columns) * g.tile_height + y;
    return texture(atlas, (ax + 0.5) / g.atlas_width, (ay + 0.5) / g.atlas_height, 0, 0, 0, 0,
                   "interp", "closest", "wrap", "clamp");
}

// Bilinear between the four texels around (u, v), wrapping at the tile edges.
color ecoat_spatial(string atlas, EcoatGrid g, int slot, float u, float v)
{
    float x = u * g.tile_width - 0.5;
    float y = v * g.tile_height - 0.5;
    float fx = floor(x);
    float fy = floor(y);
    float ax = x - fx;
    float ay = y - fy;
    int x0 = ecoat_wrap((int)fx, g.tile_width);
    int x1 = ecoat_wrap((int)fx + 1, g.tile_width);
    int y0 = ecoat_wrap((int)fy, g.tile_height);
    int y1 = ecoat_wrap((int)fy + 1, g.tile_height);
    color a = ecoat_texel(atlas, g, slot, x0, y0);
    color b = ecoat_texel(atlas, g, slot, x1, y0);
    color c = ecoat_texel(atlas, g, slot, x0, y1);
    color d = ecoat_texel(atlas, g, slot, x1, y1);
    return (1 - ay) * ((1 - ax) * a + ax * b) + ay * ((1 - ax) * c + ax * d);
}

// R: the cell's slot (-1: not captured); G: the nearest captured slot.
color ecoat_cell(string cells, EcoatGrid g, int ih, int id)
{
    return texture(cells, (ih + 0.5) / g.cells_width, (id + 0.5) / g.cells_height, 0, 0, 0, 0,
                   "interp", "closest", "wrap", "clamp");
}

// Position along an axis of `count` samples: lower index, fraction, nearest.
void ecoat_locate(float t_in, int count, output int lo, output float frac, output int nearest)
{
    if (count <= 1) {
        lo = 0;
        frac = 0.0;
        nearest = 0;
        return;
    }
    float t = clamp(t_in, 0.0, (float)(count - 1));
    lo = min((int)floor(t), count - 2);
    frac = t - lo;
    nearest = (int)floor(t + 0.5);
}

color ecoat_lookup(vector wi, vector wv, normal n, float u, float v, string atlas, string cells,
                   EcoatGrid g)
{
    vector h = normalize(wi + wv);
    float theta_h = degrees(acos(clamp(dot(n, h), -1.0, 1.0)));
    float theta_d = degrees(acos(clamp(dot(wi, h), -1.0, 1.0)));
    float th = g.theta_h_square_root ? g.theta_h_count * sqrt(max(theta_h, 0.0) / 90.0)
                                     : theta_h / g.theta_h_step;
    float td = theta_d / g.theta_d_step;
    int h0, d0, hn, dn;
    float hf, df;
    ecoat_locate(th, g.theta_h_count, h0, hf, hn);
    ecoat_locate(td, g.theta_d_count, d0, df, dn);

    color acc = color(0);
    float wsum = 0.0;
    for (int corner = 0; corner < 4; ++corner) {
        int upper_h = corner & 1;
        int upper_d = (corner >> 1) & 1;
        if ((upper_h && g.theta_h_count == 1) || (upper_d && g.theta_d_count == 1))
            continue;
        float w = (upper_h ? hf : 1.0 - hf) * (upper_d ? df : 1.0 - df);
        if (w <= 0.0)
            continue;
        color cell = ecoat_cell(cells, g, h0 + upper_h, d0 + upper_d);
        int slot = (int)cell[0];
        if (slot < 0)
            continue;
        acc += w * ecoat_spatial(atlas, g, slot, u, v);
        wsum += w;
    }
    if (wsum <= 0.0) {
        color nearest_cell = ecoat_cell(cells, g, hn, dn);
        int nearest_slot = (int)nearest_cell[1];
        return ecoat_spatial(atlas, g, nearest_slot, u, v);
    }
    return acc / wsum;
}
