// import_utia.cpp — a UTIA BTF folder to a dataset (ecoat import utia): the
// angles from each image's name, the whole image as the tile, the BTF plan's
// 81 x 81 ring directions (ecoat/capture.h).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "capture/capture_io.h"
#include "capture/import_images.h"
#include "capture/import_table.h"
#include "ecoat/capture.h"

namespace ecoat {

namespace fs = std::filesystem;
using capture::ColorConverter;
using capture::Row;
using capture::Table;

namespace {

// UTIA's names: tl{theta_i}_pl{phi_i}_tv{theta_v}_pv{phi_v}, three digits each.
bool parse_utia_name(const std::string& name, Row& row)
{
    int ti, pi, tv, pv;
    char ext[8] = {0};
    if (std::sscanf(name.c_str(), "tl%3d_pl%3d_tv%3d_pv%3d.%7s", &ti, &pi, &tv, &pv, ext) != 5) return false;
    std::string e = capture::lower(ext);
    if (e != "png" && e != "exr") return false;
    row.theta_i = ti, row.phi_i = pi, row.theta_v = tv, row.phi_v = pv;
    // PNG in sRGB, EXR in CIE XYZ (D65): the UTIA database's conventions.
    row.color_space = e == "png" ? "srgb" : "xyz";
    return true;
}

}  // namespace

Result<Dataset> import_utia(const std::string& dir, const UtiaOptions& u)
{
    using R = Result<Dataset>;
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) return R::failure("UTIA folder '" + dir + "': not a folder");
    Table table;
    table.path = dir;
    std::vector<std::string> names;
    for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
         it.increment(ec))
        if (it->is_regular_file()) names.push_back(it->path().string());
    if (ec) return R::failure("UTIA folder '" + dir + "': " + ec.message());
    std::sort(names.begin(), names.end());
    for (const auto& path : names) {
        Row row;
        if (!parse_utia_name(fs::path(path).filename().string(), row)) continue;
        row.number = int(table.rows.size()) + 1;
        row.file = path;
        if (row.theta_i > 90 || row.theta_v > 90 || row.phi_i >= 360 || row.phi_v >= 360)
            return R::failure("UTIA folder '" + dir + "': image '" + path + "': angles out of range");
        table.rows.push_back(row);
    }
    if (table.rows.empty())
        return R::failure("UTIA folder '" + dir + "': no images named tlTTT_plPPP_tvTTT_pvPPP.png|.exr");
    auto color = ColorConverter::open(u.color);
    if (!color) return R::failure(color.error());
    // The tile is the whole image, at its own size.
    auto first = capture::read_photo(table.rows[0].file, *color, table.rows[0].color_space);
    if (!first) return R::failure("UTIA folder '" + dir + "': " + first.error());
    ImportImagesOptions o;
    o.plan = PlanOptions::paper_defaults(Representation::btf);
    o.tolerance_deg = u.tolerance_deg;
    o.color = u.color;
    o.geometry.mode = TileGeometry::Mode::whole;
    o.tile_size = std::max(first->width, first->height);
    o.tile_mm = u.tile_mm;
    o.calibration = u.scale;
    o.threads = u.threads;
    return capture::import_photos(table, o, *color);
}

}  // namespace ecoat
