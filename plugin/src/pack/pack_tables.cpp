// The pack's tables (pack_pvt.h): the cells, the corners, the pattern, the
// means, and Native's textures.
#include <OpenImageIO/imagebuf.h>

#include <algorithm>
#include <array>
#include <string>
#include <utility>
#include <vector>

#include "ecoat/btf.h"
#include "ecoat/contract.h"
#include "ecoat/pack.h"
#include "pack/pack_pvt.h"

namespace ecoat::pack {

using OIIO::ImageBuf;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

namespace {

constexpr int kMeansWidth = 256;  // slots per row of ecoat_means.exr

// Per grid cell, R = its slot (-1: not captured), G = the slot of the
// nearest captured cell; a BTF's: the slot shown there (pack.h).
Status write_cells(const Dataset& d, const SpecularLobe& lobe, PackFolder& folder)
{
    const bool btf = d.header.plan.representation == Representation::btf;
    const AngularGrid& g = d.plan.grid;
    const auto [cw, ch] = cells_size(d);
    ImageSpec spec(cw, ch, 3, TypeDesc::FLOAT);
    ImageBuf cells(spec, OIIO::InitializePixels::Yes);
    if (btf) {
        const std::vector<int> shown = btf_shown_slots(d.plan, lobe);
        for (int i = 0; i < kBtfDirections; ++i)
            for (int v = 0; v < kBtfDirections; ++v) {
                float px[3] = {float(shown[i * kBtfDirections + v]), float(shown[i * kBtfDirections + v]),
                               0.f};
                cells.setpixel(v, i, px, 3);
            }
    } else {
        for (int ih = 0; ih < g.theta_h.count; ++ih)
            for (int rest = 0; rest < ch; ++rest) {
                int cell = ih * ch + rest;  // cell_index: theta_h is the slowest axis
                float px[3] = {float(d.plan.cell_slot[cell]), float(d.plan.nearest_slot[cell]), 0.f};
                cells.setpixel(ih, rest, px, 3);
            }
    }
    return folder.write_texture(cells, kCellsFile, false);
}

// The corners: per cell, the slots of the 2 x 2 cells from it along the
// grid's first two axes that vary, so that the shader reads the slots of four
// corners of its interpolation at once (a BTF: one texel, unused).
Status write_corners(const Dataset& d, PackFolder& folder)
{
    const bool btf = d.header.plan.representation == Representation::btf;
    const AngularGrid& g = d.plan.grid;
    const auto [cw, ch] = cells_size(d);
    ImageBuf corners(ImageSpec(btf ? 1 : cw, btf ? 1 : ch, 4, TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
    const float none[4] = {-1.f, -1.f, -1.f, -1.f};
    if (btf) corners.setpixel(0, 0, none, 4);
    const Axis* axes[4] = {&g.theta_h, &g.theta_d, &g.phi_d, &g.phi_h};
    int first[2] = {-1, -1};
    for (int k = 0, n = 0; k < 4 && n < 2; ++k)
        if (axes[k]->count > 1) first[n++] = k;
    for (int cell = 0; !btf && cell < g.cell_count(); ++cell) {
        int idx[4] = {cell / (g.theta_d.count * g.phi_d.count * g.phi_h.count),
                      cell / (g.phi_d.count * g.phi_h.count) % g.theta_d.count,
                      cell / g.phi_h.count % g.phi_d.count, cell % g.phi_h.count};
        float px[4];
        for (int q = 0; q < 4; ++q) {
            int at[4] = {idx[0], idx[1], idx[2], idx[3]};
            bool inside = true;
            for (int j = 0; j < 2; ++j) {
                if (!((q >> j) & 1)) continue;
                const int k = first[j];
                if (k < 0) {
                    inside = false;
                    continue;
                }
                at[k] += 1;  // the upper neighbour, as the lookup's locate() takes it
                if (at[k] == axes[k]->count) {
                    if (axes[k]->kind == AxisKind::periodic)
                        at[k] = 0;
                    else
                        inside = false;
                }
            }
            px[q] = inside ? float(d.plan.cell_slot[size_t(g.cell_index(at[0], at[1], at[2], at[3]))]) : -1.f;
        }
        corners.setpixel(idx[0], cell % ch, px, 4);
    }
    return folder.write_texture(corners, kCornersFile, false);
}

}  // namespace

SlotMeans::SlotMeans(int slots, int tile_width, int tile_height)
    : tile_width_(tile_width),
      tile_height_(tile_height),
      means_(size_t(slots)),
      ratio_sum_(size_t(tile_width) * size_t(tile_height) * 3, 0.0)
{
}

void SlotMeans::add(int slot, const float* tile)
{
    const size_t texels = size_t(tile_width_) * size_t(tile_height_);
    std::array<double, 3> s{0, 0, 0};
    for (size_t k = 0; k < texels; ++k)
        for (int c = 0; c < 3; ++c) s[c] += tile[k * 3 + c];
    means_[size_t(slot)] = {float(s[0] / double(texels)), float(s[1] / double(texels)),
                            float(s[2] / double(texels))};
    for (int c = 0; c < 3; ++c) {
        const double mean = s[size_t(c)] / double(texels);
        if (mean <= 1e-9) continue;
        for (size_t k = 0; k < texels; ++k) ratio_sum_[k * 3 + size_t(c)] += tile[k * 3 + size_t(c)] / mean;
        ratio_count_[size_t(c)] += 1.0;
    }
}

std::vector<float> SlotMeans::pattern() const
{
    const size_t texels = size_t(tile_width_) * size_t(tile_height_);
    std::vector<float> p(texels * 3, 1.f);
    for (int c = 0; c < 3; ++c) {
        if (ratio_count_[size_t(c)] <= 0.0) continue;
        double total = 0.0;
        for (size_t k = 0; k < texels; ++k) total += ratio_sum_[k * 3 + size_t(c)];
        // At most 16 times the mean (a glint), then the mean made 1 again.
        double clipped = 0.0;
        for (size_t k = 0; k < texels; ++k) {
            const double v = std::min(16.0, ratio_sum_[k * 3 + size_t(c)] * double(texels) / total);
            p[k * 3 + size_t(c)] = float(v);
            clipped += v;
        }
        for (size_t k = 0; k < texels; ++k)
            p[k * 3 + size_t(c)] = float(p[k * 3 + size_t(c)] * double(texels) / clipped);
    }
    return p;
}

CellsSize cells_size(const Dataset& d)
{
    if (d.header.plan.representation == Representation::btf) return {kBtfDirections, kBtfDirections};
    const AngularGrid& g = d.plan.grid;
    return {g.theta_h.count, g.cell_count() / g.theta_h.count};
}

MeansSize means_size(int slots)
{
    const int w = std::min(slots, kMeansWidth);
    return {w, (slots + w - 1) / w};
}

Status write_tables(const Dataset& layout, const SpecularLobe& lobe, const SlotMeans& means,
                    PackFolder& folder)
{
    if (Status st = write_cells(layout, lobe, folder); !st) return st;
    if (Status st = write_corners(layout, folder); !st) return st;
    const int tw = means.tile_width(), th = means.tile_height();
    ImageBuf pattern(ImageSpec(tw, th, 3, TypeDesc::HALF), OIIO::InitializePixels::Yes);
    const std::vector<float> p = means.pattern();
    pattern.set_pixels(OIIO::ROI(0, tw, 0, th, 0, 1, 0, 3), TypeDesc::FLOAT, p.data());
    if (Status st = folder.write_texture(pattern, kPatternFile, true); !st) return st;
    // Each slot's mean, slot s at texel (s % width, s / width): what a tile
    // seen from afar blends into.
    const int slots = int(means.means().size());
    const auto [mw, mh] = means_size(slots);
    ImageBuf image(ImageSpec(mw, mh, 3, TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
    for (int slot = 0; slot < slots; ++slot) {
        const Rgb& m = means.means()[size_t(slot)];
        const float px[3] = {m.r, m.g, m.b};
        image.setpixel(slot % mw, slot / mw, px, 3);
    }
    return folder.write_texture(image, kMeansFile, false);
}

Result<nlohmann::json> write_native(const NativeFit& fit, PackFolder& folder)
{
    using R = Result<nlohmann::json>;
    const int w = fit.width, h = fit.height;
    ImageBuf normal(ImageSpec(w, h, 3, TypeDesc::HALF), OIIO::InitializePixels::Yes);
    ImageBuf colour(ImageSpec(w, h, 3, TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
    ImageBuf roughness(ImageSpec(w, h, 3, TypeDesc::HALF), OIIO::InitializePixels::Yes);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const FlakeTexel& f = fit.flakes[size_t(y) * size_t(w) + size_t(x)];
            const int row = h - 1 - y;
            // Blender's Normal Map: rgb = n / 2 + 1/2 in (tangent, bitangent, normal).
            const float n[3] = {float(0.5 * f.normal.x + 0.5), float(0.5 * f.normal.y + 0.5),
                                float(0.5 * f.normal.z + 0.5)};
            const float c[3] = {f.color.r, f.color.g, f.color.b};
            const float r[3] = {float(f.roughness), float(f.roughness), float(f.roughness)};
            normal.setpixel(x, row, n, 3);
            colour.setpixel(x, row, c, 3);
            roughness.setpixel(x, row, r, 3);
        }
    ImageBuf view(ImageSpec(int(fit.view_color.size()), 1, 3, TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
    for (size_t k = 0; k < fit.view_color.size(); ++k) {
        const float v[3] = {fit.view_color[k].r, fit.view_color[k].g, fit.view_color[k].b};
        view.setpixel(int(k), 0, v, 3);
    }
    for (const auto& [image, name] : {std::pair{&normal, kFlakeNormalFile},
                                      {&colour, kFlakeColorFile},
                                      {&roughness, kFlakeRoughnessFile},
                                      {&view, kViewColorFile}})
        if (Status st = folder.write_texture(*image, name, false); !st) return R::failure(st.error());
    const ClosureFit& b = fit.base;
    return nlohmann::json{
        {"flake_normal", kFlakeNormalFile},
        {"flake_color", kFlakeColorFile},
        {"flake_roughness", kFlakeRoughnessFile},
        {"view_color", kViewColorFile},
        {"view_color_width", int(fit.view_color.size())},
        {"flake_beckmann", fit.beckmann_flakes ? 1 : 0},
        {"tile_width", w},
        {"tile_height", h},
        {"diffuse_albedo", {b.diffuse.r, b.diffuse.g, b.diffuse.b}},
        {"glossy_color", {b.glossy.r, b.glossy.g, b.glossy.b}},
        {"glossy_roughness", b.glossy_roughness},
        {"coat_weight", b.coat_weight},
        {"coat_ior", b.coat_ior},
        {"coat_roughness", b.coat_roughness},
    };
}

}  // namespace ecoat::pack
