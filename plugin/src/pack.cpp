#include "ecoat/pack.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ecoat/log.h"

namespace ecoat {

namespace fs = std::filesystem;
using OIIO::ImageBuf;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

namespace {

std::string_view axis_kind_name(AxisKind k)
{
    switch (k) {
        case AxisKind::fixed:
            return "fixed";
        case AxisKind::square_root:
            return "square_root";
        case AxisKind::uniform:
            return "uniform";
        case AxisKind::periodic:
            return "periodic";
    }
    return "fixed";
}

nlohmann::json axis_json(const Axis& a)
{
    return {{"kind", axis_kind_name(a.kind)},
            {"count", a.count},
            {"step", a.step},
            {"fixed_value", a.fixed_value}};
}

Status make_tx(const ImageBuf& image, const fs::path& target, bool mipmap)
{
    fs::path tmp = target.parent_path() / (".partial-" + target.filename().string());
    ImageSpec config;
    config.attribute("maketx:fileformatname", "openexr");
    config.attribute("maketx:nomipmap", mipmap ? 0 : 1);
    config.attribute("maketx:filtername", "box");
    config.attribute("compression", "zip");
    config.attribute("wrapmodes", "clamp,clamp");
    std::ostringstream messages;
    if (!OIIO::ImageBufAlgo::make_texture(OIIO::ImageBufAlgo::MakeTxTexture, image, tmp.string(), config,
                                          &messages)) {
        std::error_code ec;
        fs::remove(tmp, ec);
        return Status::failure("cannot write texture '" + target.string() + "': " + OIIO::geterror() + " " +
                               messages.str());
    }
    std::error_code ec;
    fs::rename(tmp, target, ec);
    if (ec) return Status::failure("cannot write texture '" + target.string() + "': " + ec.message());
    return {};
}

// Diffuse albedo of the base layer, for Cycles' own closures under world and
// bounce light: pi times the mean BRDF away from the highlight (theta_h >= 30).
std::array<double, 3> base_albedo(const Dataset& d)
{
    std::array<double, 3> sum{0, 0, 0};
    size_t n = 0;
    const size_t texels = size_t(d.header.tile_width) * d.header.tile_height;
    for (int s = 0; s < d.slot_count(); ++s) {
        if (d.plan.samples[s].theta_h < 30.0) continue;
        const float* t = d.texel(s, 0, 0);
        for (size_t k = 0; k < texels; ++k)
            for (int c = 0; c < 3; ++c) sum[c] += t[k * 3 + c];
        n += texels;
    }
    std::array<double, 3> albedo{0, 0, 0};
    if (n == 0) return albedo;
    for (int c = 0; c < 3; ++c) albedo[c] = std::min(1.0, kPi * sum[c] / double(n));
    return albedo;
}

// Mean BRDF of a slot over its tile.
double slot_mean(const Dataset& d, int slot)
{
    const size_t texels = size_t(d.header.tile_width) * d.header.tile_height;
    const float* t = d.texel(slot, 0, 0);
    double s = 0;
    for (size_t k = 0; k < texels * 3; ++k) s += t[k];
    return s / double(texels * 3);
}

}  // namespace

Status pack_dataset(const Dataset& d, const std::string& out_dir, const std::string& source_path,
                    const LookupOptions& options)
{
    const bool btf = d.header.plan.representation == Representation::btf;
    const SpecularLobe lobe = options.resolve(d.header);
    std::error_code ec;
    fs::create_directories(out_dir, ec);
    if (ec) return Status::failure("cannot create pack folder '" + out_dir + "': " + ec.message());
    fs::path dir(out_dir);
    // A stale manifest must not describe new, half-written textures.
    fs::remove(dir / "ecoat_pack.json", ec);

    const int cols = d.atlas_columns();
    const int rows = (d.slot_count() + cols - 1) / cols;
    const int tw = d.header.tile_width, th = d.header.tile_height;
    log_info("packing " + std::to_string(d.slot_count()) + " images into " + out_dir);

    {
        ImageSpec spec(cols * tw, rows * th, 3, TypeDesc::HALF);
        ImageBuf atlas(spec, OIIO::InitializePixels::Yes);
        std::vector<float> row(size_t(tw) * 3);
        for (int s = 0; s < d.slot_count(); ++s) {
            int x0 = (s % cols) * tw, y0 = (s / cols) * th;
            for (int y = 0; y < th; ++y)
                atlas.set_pixels(OIIO::ROI(x0, x0 + tw, y0 + y, y0 + y + 1, 0, 1, 0, 3), TypeDesc::FLOAT,
                                 d.texel(s, 0, y));
        }
        if (Status st = make_tx(atlas, dir / "ecoat_atlas.exr", true); !st) return st;
    }

    const AngularGrid& g = d.plan.grid;
    const int cw = btf ? kBtfDirections : g.theta_h.count;
    const int ch = btf ? kBtfDirections : g.cell_count() / g.theta_h.count;
    if (btf) {
        std::vector<int> shown = lobe.enabled ? btf_specular_replacement() : d.plan.cell_slot;
        ImageSpec spec(cw, ch, 3, TypeDesc::FLOAT);
        ImageBuf cells(spec, OIIO::InitializePixels::Yes);
        for (int i = 0; i < kBtfDirections; ++i)
            for (int v = 0; v < kBtfDirections; ++v) {
                float px[3] = {float(shown[i * kBtfDirections + v]), float(shown[i * kBtfDirections + v]),
                               0.f};
                cells.setpixel(v, i, px, 3);
            }
        if (Status st = make_tx(cells, dir / "ecoat_cells.exr", false); !st) return st;
    } else {
        ImageSpec spec(cw, ch, 3, TypeDesc::FLOAT);
        ImageBuf cells(spec, OIIO::InitializePixels::Yes);
        for (int ih = 0; ih < g.theta_h.count; ++ih)
            for (int rest = 0; rest < ch; ++rest) {
                int cell = ih * ch + rest;  // cell_index: theta_h is the slowest axis
                float px[3] = {float(d.plan.cell_slot[cell]), float(d.plan.nearest_slot[cell]), 0.f};
                cells.setpixel(ih, rest, px, 3);
            }
        if (Status st = make_tx(cells, dir / "ecoat_cells.exr", false); !st) return st;
    }

    auto albedo = base_albedo(d);
    // A clear coat shows as a peak at theta_h = theta_d = 0 well above the base.
    double base_level = (albedo[0] + albedo[1] + albedo[2]) / (3.0 * kPi);
    int top_slot = btf ? 0 : d.plan.cell_slot[0];
    double peak = top_slot >= 0 ? slot_mean(d, top_slot) : 0.0;
    bool has_coat = peak > 2.0 * base_level + 1e-6;

    nlohmann::json j = {
        {"format_version", kPackFormatVersion},
        {"representation", representation_name(d.header.plan.representation)},
        {"slot_count", d.slot_count()},
        {"tile_width", tw},
        {"tile_height", th},
        {"tile_size_mm", d.header.tile_size_mm},
        {"atlas_columns", cols},
        {"atlas_width", cols * tw},
        {"atlas_height", rows * th},
        {"cells_width", cw},
        {"cells_height", ch},
        {"axes",
         {{"theta_h", axis_json(g.theta_h)},
          {"theta_d", axis_json(g.theta_d)},
          {"phi_d", axis_json(g.phi_d)},
          {"phi_h", axis_json(g.phi_h)}}},
        {"max_elevation", d.header.plan.max_elevation},
        {"base_albedo", {albedo[0], albedo[1], albedo[2]}},
        {"clear_coat", {{"weight", has_coat ? 1.0 : 0.0}, {"ior", 1.5}, {"roughness", 0.05}}},
        {"specular",
         {{"enabled", lobe.enabled},
          {"k", lobe.k},
          {"color", {lobe.color.r, lobe.color.g, lobe.color.b}},
          {"alpha", lobe.alpha}}},
        {"source", d.header.source},
        {"source_dataset", source_path.empty() ? "" : fs::absolute(source_path).string()},
        {"atlas", "ecoat_atlas.exr"},
        {"cells", "ecoat_cells.exr"},
    };
    fs::path manifest = dir / "ecoat_pack.json";
    fs::path tmp = dir / ".partial-ecoat_pack.json";
    {
        std::ofstream f(tmp);
        f << j.dump(2) << "\n";
        if (!f) return Status::failure("cannot write '" + manifest.string() + "'");
    }
    fs::rename(tmp, manifest, ec);
    if (ec) return Status::failure("cannot write '" + manifest.string() + "': " + ec.message());
    return {};
}

}  // namespace ecoat
