// import_images.cpp — captured photographs to a dataset (ecoat import images).
//
// Steps: read the table (CSV or JSON) and check every row (import_table.h);
// infer or build the plan and match each plan sample to a photograph within a
// tolerance (plan_match.h); for each matched photograph read it (OIIO),
// convert its colour to linear Rec.709 (OCIO), find the tile (crop, corners or
// the fiducial markers, markers.h), rectify it (homography, OIIO's warp) to
// the tile size and divide by the exposure (photo_tiles.h); then divide by the
// white reference at the same geometry and multiply by albedo / pi (or
// multiply by a calibration factor) to get the BRDF in 1/sr (calibrate.h).
#include "capture/import_images.h"

#include <algorithm>
#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "capture/calibrate.h"
#include "capture/photo_tiles.h"
#include "capture/plan_match.h"
#include "ecoat/log.h"
#include "ecoat/lookup.h"

namespace ecoat {
namespace capture {

namespace {

namespace fs = std::filesystem;

// The white-reference table's row for each matched sample (`samples[k]`,
// photographed by `table`'s row `rows[k]`), matched to the same plan.
Status match_white_reference(const std::string& path, const SamplingPlan& plan, const Table& table,
                             const std::vector<int>& samples, const std::vector<int>& rows,
                             double tolerance_deg, Table& white, std::vector<int>& white_rows)
{
    auto wt = read_table(path);
    if (!wt) return Status::failure("--white-reference: " + wt.error());
    white = wt.take();
    Matching wm = match(plan, white, tolerance_deg);
    for (size_t k = 0; k < samples.size(); ++k) {
        int wr = wm.row_of_sample[samples[k]];
        if (wr < 0)
            return Status::failure("white reference '" + path + "': no photo for " +
                                   describe_sample(plan, samples[k]) + " (" +
                                   table.where(table.rows[rows[k]]) + ")");
        white_rows.push_back(wr);
    }
    return {};
}

// Fills each sample without a photo from the nearest photographed one
// (`samples`), with one warning that names the first five.
void fill_missing(Dataset& d, const Matching& m, const std::vector<int>& samples, const Table& table)
{
    const size_t texels = size_t(d.header.tile_width) * size_t(d.header.tile_height) * 3;
    std::string names;
    int named = 0;
    for (size_t s = 0; s < m.row_of_sample.size(); ++s) {
        if (m.row_of_sample[s] >= 0) continue;
        const int nearest = nearest_photographed(m.plan, samples, int(s));
        std::copy_n(d.texel(nearest, 0, 0), texels, d.texel(int(s), 0, 0));
        if (named++ < 5) names += (named > 1 ? "; " : "") + describe_sample(m.plan, int(s));
    }
    log_warning("table '" + table.path + "': " + std::to_string(m.missing) +
                " samples filled from the nearest photographed: " + names + (named > 5 ? "; ..." : ""));
}

}  // namespace

Result<Dataset> import_photos(const Table& table, const ImportImagesOptions& o, const ColorConverter& color)
{
    using R = Result<Dataset>;
    auto matching = choose_plan(table, o);
    if (!matching) return R::failure(matching.error());
    Matching& m = *matching;
    log_info("table '" + table.path + "': " + describe_plan(m.plan.options) + ", " +
             std::to_string(m.plan.samples.size() - m.missing) + " of " +
             std::to_string(m.plan.samples.size()) + " samples photographed");
    for (size_t r = 0; r < table.rows.size(); ++r)
        if (m.sample_of_row[r] < 0)
            log_warning(table.where(table.rows[r]) + " (photo '" + table.rows[r].file +
                        "') is extra: " + m.extra_reason[r]);

    std::vector<int> samples, rows;
    for (size_t s = 0; s < m.row_of_sample.size(); ++s)
        if (m.row_of_sample[s] >= 0) samples.push_back(int(s)), rows.push_back(m.row_of_sample[s]);

    std::optional<Table> white;
    std::vector<int> white_rows;
    if (!o.white_reference.empty()) {
        white.emplace();
        if (Status st = match_white_reference(o.white_reference, m.plan, table, samples, rows,
                                              o.tolerance_deg, *white, white_rows);
            !st)
            return R::failure(st.error());
    }

    // With a white reference in the same fixture, the markers are found in
    // its photos (exposed for the white, they show the board and markers
    // well, where a glinting sample's exposure may not) and the same corners
    // rectify both photos, so that the ratio compares the same points.
    std::vector<std::vector<float>> tiles, white_tiles;
    std::vector<std::array<Point2, 4>> white_corners, corners;
    if (white)
        if (Status st = tiles_of(*white, white_rows, o, color, white_tiles,
                                 "importing " + std::to_string(rows.size()) + " white-reference photos", {},
                                 white_corners);
            !st)
            return R::failure(st.error());
    const bool share = white && o.geometry.mode == TileGeometry::Mode::markers;
    if (Status st =
            tiles_of(table, rows, o, color, tiles, "importing " + std::to_string(rows.size()) + " photos",
                     share ? white_corners : std::vector<std::array<Point2, 4>>{}, corners);
        !st)
        return R::failure(st.error());

    DatasetHeader header;
    header.plan = m.plan.options;
    header.tile_width = header.tile_height = o.tile_size;
    header.tile_size_mm = o.tile_mm;
    header.source = "import images " + fs::path(table.path).filename().string();
    auto d = make_empty_dataset(header);
    if (!d) return R::failure(d.error());

    if (white) {
        if (Status st = calibrate_with_white(*d, m.plan, samples, tiles, *white, white_rows, white_tiles,
                                             o.white_albedo);
            !st)
            return R::failure(st.error());
    } else {
        calibrate_with_factor(*d, samples, tiles, o.calibration);
    }

    if (m.missing > 0) fill_missing(*d, m, samples, table);
    if (m.plan.options.representation == Representation::btf)
        d->header.specular = fit_btf_specular(*d, nullptr);
    return d;
}

}  // namespace capture

Result<Dataset> import_images(const ImportImagesOptions& o)
{
    using R = Result<Dataset>;
    if (o.tile_size < 1 || o.tile_size > 4096) return R::failure("tile size must lie in 1..4096 px");
    if (!(o.tolerance_deg > 0.0)) return R::failure("the matching tolerance must be positive");
    if (o.geometry.mode == TileGeometry::Mode::unset)
        return R::invalid("table '" + o.table +
                          "': no rectification: give --markers auto, --crop X,Y,W,H or --corners to find the "
                          "tile in each photo, or --whole-photo to average the whole photo as the tile");
    if (!o.white_reference.empty() && !(o.white_albedo > 0.0 && o.white_albedo <= 1.0))
        return R::failure("the white reference's albedo must lie in (0, 1]");
    auto color = capture::ColorConverter::open(o.color);
    if (!color) return R::failure(color.error());
    if (!o.color.color_space.empty())
        if (auto cs = color->resolve(o.color.color_space); !cs)
            return R::failure("option --color-space: " + cs.error());
    log_debug("OCIO config: " + color->source());
    auto table = capture::read_table(o.table);
    if (!table) return R::failure(table.error());
    return capture::import_photos(*table, o, *color);
}

}  // namespace ecoat
