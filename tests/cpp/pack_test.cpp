#include "ecoat/pack.h"

#include "ecoat/closure_fit.h"
#include "ecoat/lookup.h"
#include "ecoat/shader_inputs.h"

#include <OpenImageIO/hash.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "test_util.h"

using namespace ecoat;
namespace fs = std::filesystem;

TEST(Pack, WritesTexturesTheShaderCanAddress)
{
    fs::path dir = test::temp_dir("pack_basic");
    Dataset d = test::numbered_dataset(Representation::bivariate_isotropic, 8);
    // Round through the file so the texels are the half-float values the pack sees.
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    Dataset r = read_dataset((dir / "d.exr").string()).take();
    ASSERT_TRUE(pack_dataset(r, (dir / "pack").string(), (dir / "d.exr").string()).ok());

    std::ifstream f(dir / "pack" / "ecoat_pack.json");
    nlohmann::json j = nlohmann::json::parse(f);
    EXPECT_EQ(j["slot_count"], 83);
    // The shader's inputs, keyed by its parameter names, axis kinds as it numbers them.
    const auto& in = j["shader_inputs"];
    EXPECT_EQ(in["atlas_columns"], 10);
    EXPECT_EQ(in["theta_h_kind"], ECOAT_AXIS_SQUARE_ROOT);
    EXPECT_EQ(in["theta_d_kind"], ECOAT_AXIS_UNIFORM);
    EXPECT_EQ(in["phi_d_kind"], ECOAT_AXIS_FIXED);
    EXPECT_EQ(in["cells_width"], 18);
    EXPECT_EQ(in["cells_height"], 6);
    // Exactly the inputs osl/ecoat_inputs.h gives the pack, its files among them.
    std::vector<std::string> keys;
    for (const auto& [key, value] : in.items()) keys.push_back(key);
    std::vector<std::string> owned = pack_input_names(false);
    std::sort(keys.begin(), keys.end());
    std::sort(owned.begin(), owned.end());
    EXPECT_EQ(keys, owned);
    EXPECT_EQ(j["shader_file_inputs"].get<std::vector<std::string>>(), pack_input_names(true));
    EXPECT_EQ(in["atlas0"], "ecoat_atlas_0.exr");
    EXPECT_EQ(in["atlas15"], "ecoat_atlas_0.exr");  // unused pages repeat page 0
    EXPECT_EQ(in["pattern"], "ecoat_pattern.exr");
    EXPECT_EQ(in["means"], "ecoat_means.exr");
    EXPECT_EQ(in["corners"], "ecoat_corners.exr");
    EXPECT_EQ(j["shader_file_inputs"].size(),
              size_t(kMaxAtlasPages + 4));  // the pages, cells, corners, pattern, means
    // 8 px tiles, a power of two: MIP-filtered, in gutters of half a tile.
    EXPECT_EQ(in["atlas_mip"], 1);
    EXPECT_EQ(in["atlas_gutter_x"], 4);
    EXPECT_EQ(in["atlas_gutter_y"], 4);

    // The atlas is a tiled, MIP-mapped texture whose top level holds the texels.
    auto atlas = OIIO::ImageInput::open((dir / "pack" / "ecoat_atlas_0.exr").string());
    ASSERT_TRUE(atlas);
    EXPECT_GT(atlas->spec().tile_width, 0);
    // Each 8 px tile sits in a gutter of 4 texels of its own wrapped edges: a pitch of 16.
    const int gutter = 4, pitch = 8 + 2 * gutter, width = 10 * pitch;
    EXPECT_EQ(atlas->spec().width, width);
    EXPECT_EQ(in["atlas_width"], width);
    std::vector<float> px(size_t(atlas->spec().width) * atlas->spec().height * 3);
    ASSERT_TRUE(atlas->read_image(0, 0, 0, 3, OIIO::TypeDesc::FLOAT, px.data()));
    auto at = [&](int slot, int x, int y) {  // x, y from -4 to 11: the gutter included
        const int ax = (slot % 10) * pitch + gutter + x, ay = (slot / 10) * pitch + gutter + y;
        return px[(size_t(ay) * size_t(width) + size_t(ax)) * 3 + 1];
    };
    EXPECT_EQ(at(37, 3, 6), r.texel(37, 3, 6)[1]);
    EXPECT_EQ(at(37, -1, 6), r.texel(37, 7, 6)[1]);  // the left gutter: the right edge
    EXPECT_EQ(at(37, 8, 6), r.texel(37, 0, 6)[1]);   // the right gutter: the left edge
    EXPECT_EQ(at(37, 3, -1), r.texel(37, 3, 7)[1]);
    EXPECT_EQ(at(37, -1, 8), r.texel(37, 7, 0)[1]);   // a corner
    EXPECT_EQ(at(37, -4, 11), r.texel(37, 4, 3)[1]);  // the gutter's outer corner
    // MIP level 3, where the tile is one texel: each of its block's 2 x 2
    // texels is the tile's mean (the box filter of one period), and so is
    // slot 37's texel of the means texture. Tolerance: half-float rounding.
    double mean = 0.0;
    for (int y = 0; y < 8; ++y)
        for (int x = 0; x < 8; ++x) mean += r.texel(37, x, y)[1] / 64.0;
    std::vector<float> level3(size_t(width / 8) * (atlas->spec().height / 8) * 3);
    ASSERT_TRUE(atlas->read_image(0, 3, 0, 3, OIIO::TypeDesc::FLOAT, level3.data()));
    for (int by = 0; by < 2; ++by)
        for (int bx = 0; bx < 2; ++bx) {
            const size_t ax = size_t(7 * 2 + bx), ay = size_t(3 * 2 + by);  // slot 37: column 7, row 3
            EXPECT_NEAR(level3[(ay * size_t(width / 8) + ax) * 3 + 1], mean, 2e-3 * mean);
        }
    auto means = OIIO::ImageInput::open((dir / "pack" / "ecoat_means.exr").string());
    ASSERT_TRUE(means);
    EXPECT_EQ(in["means_width"], 83);
    std::vector<float> m(83 * 3);
    ASSERT_TRUE(means->read_image(0, 0, 0, 3, OIIO::TypeDesc::FLOAT, m.data()));
    EXPECT_NEAR(m[37 * 3 + 1], mean, 1e-5 * mean);

    auto cells = OIIO::ImageInput::open((dir / "pack" / "ecoat_cells.exr").string());
    ASSERT_TRUE(cells);
    std::vector<float> c(18 * 6 * 3);
    ASSERT_TRUE(cells->read_image(0, 0, 0, 3, OIIO::TypeDesc::FLOAT, c.data()));
    for (int ih = 0; ih < 18; ++ih)
        for (int id = 0; id < 6; ++id) {
            int cell = r.plan.grid.cell_index(ih, id, 0, 0);
            EXPECT_EQ(c[(id * 18 + ih) * 3 + 0], float(r.plan.cell_slot[cell]));
            EXPECT_EQ(c[(id * 18 + ih) * 3 + 1], float(r.plan.nearest_slot[cell]));
        }
    // The corners: each cell's slot and its upper neighbours' along theta_h,
    // theta_d and both (-1 past the grid's last theta_h or theta_d).
    auto corners = OIIO::ImageInput::open((dir / "pack" / "ecoat_corners.exr").string());
    ASSERT_TRUE(corners);
    ASSERT_EQ(corners->spec().nchannels, 4);
    std::vector<float> k(18 * 6 * 4);
    ASSERT_TRUE(corners->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, k.data()));
    auto slot_at = [&](int ih, int id) {
        return ih < 18 && id < 6 ? float(r.plan.cell_slot[r.plan.grid.cell_index(ih, id, 0, 0)]) : -1.f;
    };
    for (int ih = 0; ih < 18; ++ih)
        for (int id = 0; id < 6; ++id) {
            const float* got = &k[(id * 18 + ih) * 4];
            EXPECT_EQ(got[0], slot_at(ih, id));
            EXPECT_EQ(got[1], slot_at(ih + 1, id));
            EXPECT_EQ(got[2], slot_at(ih, id + 1));
            EXPECT_EQ(got[3], slot_at(ih + 1, id + 1));
        }
    // No temporary files are left behind.
    for (const auto& e : fs::directory_iterator(dir / "pack"))
        EXPECT_EQ(e.path().filename().string().rfind(".partial", 0), std::string::npos) << e.path();
}

// The closures the pack fits (closure_fit.h): a white Lambertian dataset is
// Cycles' Diffuse BSDF of albedo 1 and nothing else (tolerance 1e-3), and a
// metallic paint's clear coat is found.
// The pack makes the atlas's MIP levels itself: every level must hold the
// texels maketx's box filter gives for the same top level. 83 tiles of 16 px
// (pitch 32) lie 10 x 9 on the page, so the levels below the one where a
// pitch is a texel (10 x 9) have odd sides (5 x 4): maketx's other rule.
// Tolerance: none (the same float steps, then the same half rounding).
TEST(Pack, TheAtlasMipLevelsAreMaketxs)
{
    fs::path dir = test::temp_dir("pack_mip_levels");
    Dataset d = test::synth_dataset("utp", 3, 16);
    ASSERT_TRUE(pack_dataset(d, (dir / "pack").string(), "").ok());
    const std::string ours = (dir / "pack" / "ecoat_atlas_0.exr").string();
    OIIO::ImageBuf top(ours, 0, 0);
    ASSERT_TRUE(top.read(0, 0, true, OIIO::TypeDesc::HALF));
    ASSERT_EQ(top.spec().width, 320);
    ASSERT_EQ(top.spec().height, 288);
    OIIO::ImageSpec config;
    config.attribute("maketx:filtername", "box");
    config.attribute("compression", "zip");
    const std::string theirs = (dir / "maketx.exr").string();
    ASSERT_TRUE(OIIO::ImageBufAlgo::make_texture(OIIO::ImageBufAlgo::MakeTxTexture, top, theirs, config));
    auto a = OIIO::ImageInput::open(ours), b = OIIO::ImageInput::open(theirs);
    ASSERT_TRUE(a && b);
    int level = 0;
    for (; a->seek_subimage(0, level) && b->seek_subimage(0, level); ++level) {
        const OIIO::ImageSpec& sa = a->spec();
        ASSERT_EQ(sa.width, b->spec().width) << "level " << level;
        ASSERT_EQ(sa.height, b->spec().height) << "level " << level;
        std::vector<float> pa(size_t(sa.width) * sa.height * 3), pb(pa.size());
        ASSERT_TRUE(a->read_image(0, level, 0, 3, OIIO::TypeDesc::FLOAT, pa.data()));
        ASSERT_TRUE(b->read_image(0, level, 0, 3, OIIO::TypeDesc::FLOAT, pb.data()));
        size_t off = 0;
        for (size_t k = 0; k < pa.size(); ++k) off += pa[k] != pb[k];
        EXPECT_EQ(off, 0u) << "level " << level << " (" << sa.width << " x " << sa.height << ")";
    }
    EXPECT_EQ(level, 9);  // 320 x 288 down to 1 x 1
    EXPECT_FALSE(b->seek_subimage(0, level));
}

TEST(Pack, LambertIsADiffuseBsdfAndNothingElse)
{
    fs::path dir = test::temp_dir("pack_lambert");
    Dataset d = test::synth_dataset("lambert", 1, 4);
    ASSERT_TRUE(pack_dataset(d, (dir / "pack").string(), "").ok());
    std::ifstream f(dir / "pack" / "ecoat_pack.json");
    nlohmann::json j = nlohmann::json::parse(f);
    const auto& in = j["shader_inputs"];
    for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(in["diffuse_albedo"][c].get<double>(), 1.0, 1e-3);
        EXPECT_NEAR(in["glossy_color"][c].get<double>(), 0.0, 1e-3);
    }
    EXPECT_NEAR(in["coat_weight"].get<double>(), 0.0, 1e-3);
    EXPECT_LT(j["closure_fit_residual"].get<double>(), 1e-3);
}

TEST(Pack, AMetallicPaintsClearCoatIsFitted)
{
    fs::path dir = test::temp_dir("pack_metallic");
    Dataset d = test::synth_dataset("metallic", 1, 4);
    ASSERT_TRUE(pack_dataset(d, (dir / "pack").string(), "").ok());
    std::ifstream f(dir / "pack" / "ecoat_pack.json");
    nlohmann::json j = nlohmann::json::parse(f);
    const auto& in = j["shader_inputs"];
    EXPECT_GT(in["coat_weight"].get<double>(), 0.3);  // found: 0.49 (a fit that overshoots little)
    EXPECT_LT(in["coat_roughness"].get<double>(), 0.3);
    // The glints are left to the data: the fit is of relative errors, so it
    // gives up some of the highlight's shoulder (in absolute terms most of
    // what is left) to follow the data everywhere else.
    EXPECT_LT(j["closure_fit_residual"].get<double>(), 0.5);

    // The fit follows each image's lower envelope (native_fit.h), so that the
    // residual above it is not negative: off the highlight (theta_h 25 to 45
    // degrees), where most of a surface's pixels are, within 25% of the
    // tile's darkest texel, and at the highlight within 10% of it (0.86-0.96
    // seen), and never more than 2% above it.
    ClosureFit fit;
    fit.diffuse = {in["diffuse_albedo"][0].get<float>(), in["diffuse_albedo"][1].get<float>(),
                   in["diffuse_albedo"][2].get<float>()};
    fit.glossy = {in["glossy_color"][0].get<float>(), in["glossy_color"][1].get<float>(),
                  in["glossy_color"][2].get<float>()};
    fit.glossy_roughness = in["glossy_roughness"].get<double>();
    fit.coat_weight = in["coat_weight"].get<double>();
    fit.coat_ior = in["coat_ior"].get<double>();
    fit.coat_roughness = in["coat_roughness"].get<double>();
    DatasetEvaluator data(std::make_shared<const Dataset>(d));
    auto lowest_green = [&](const HalfDiffDeg& a) {
        double low = 1e300;
        for (int y = 0; y < 4; ++y)
            for (int x = 0; x < 4; ++x)
                low = std::min(low, double(data.evaluate_half_diff(a, (x + 0.5) / 4, (y + 0.5) / 4).g));
        return low;
    };
    for (double theta_h : {0.0, 25.0, 35.0, 45.0})
        for (double theta_d : {10.0, 30.0}) {
            const HalfDiffDeg a{theta_h, 0.0, theta_d, 90.0};
            const DirectionPair p = directions_from_half_diff(a);
            const double ratio = closure_fit_brdf(fit, p.wi, p.wv).g / lowest_green(a);
            std::printf("theta_h %.0f theta_d %.0f: fit / lowest texel %.3f\n", theta_h, theta_d, ratio);
            EXPECT_LT(ratio, 1.02) << "the fit above the lower envelope at theta_h " << theta_h;
            if (theta_h == 0.0) {
                EXPECT_NEAR(ratio, 1.0, 0.1) << "theta_h " << theta_h << " theta_d " << theta_d;
            } else {
                EXPECT_GT(ratio, 0.8) << "theta_h " << theta_h << " theta_d " << theta_d;
                EXPECT_LT(ratio, 1.25) << "theta_h " << theta_h << " theta_d " << theta_d;
            }
        }

    // The texel pattern the fitted base follows: mean 1, and the flakes in it.
    OIIO::ImageBuf pattern((dir / "pack" / "ecoat_pattern.exr").string());
    ASSERT_TRUE(pattern.read(0, 0, true, OIIO::TypeDesc::FLOAT));
    ASSERT_EQ(pattern.spec().width, d.header.tile_width);
    auto stats = OIIO::ImageBufAlgo::computePixelStats(pattern);
    for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(stats.avg[size_t(c)], 1.0, 1e-3);
        EXPECT_GT(stats.stddev[size_t(c)], 0.1);
    }
}

TEST(Pack, AUniformTileHasAFlatPattern)
{
    fs::path dir = test::temp_dir("pack_flat");
    Dataset d = test::synth_dataset("lambert", 1, 4);
    ASSERT_TRUE(pack_dataset(d, (dir / "pack").string(), "").ok());
    OIIO::ImageBuf pattern((dir / "pack" / "ecoat_pattern.exr").string());
    ASSERT_TRUE(pattern.read(0, 0, true, OIIO::TypeDesc::FLOAT));
    auto stats = OIIO::ImageBufAlgo::computePixelStats(pattern);
    for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(stats.min[size_t(c)], 1.0, 1e-3);
        EXPECT_NEAR(stats.max[size_t(c)], 1.0, 1e-3);
    }
}

TEST(Pack, UnwritableFolderIsReported)
{
    Dataset d = test::numbered_dataset();
    Status s = pack_dataset(d, "/proc/ecoat-cannot-be-here", "");
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.error().find("/proc/ecoat-cannot-be-here"), std::string::npos) << s.error();
}

TEST(Pack, ManyImagesGoToSeveralPagesReadPageByPage)
{
    fs::path dir = test::temp_dir("pack_pages");
    Dataset d = test::numbered_dataset(Representation::bivariate_isotropic, 8);
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    Dataset r = read_dataset((dir / "d.exr").string()).take();
    PackOptions small;
    // 2 x 2 tiles of 8 px with MIP gutters (16 px) a page would need 21 pages:
    // more than the shader addresses, so the pack falls back to 1-texel gutters
    // and point lookups, 4 x 4 tiles (10 px) a page, 6 pages.
    small.page_size = 40;
    ASSERT_TRUE(pack_dataset_file((dir / "d.exr").string(), (dir / "pack").string(), {}, small).ok());
    std::ifstream f(dir / "pack" / "ecoat_pack.json");
    nlohmann::json j = nlohmann::json::parse(f);
    ASSERT_EQ(j["atlas_pages"].size(), 6u);
    EXPECT_EQ(j["shader_inputs"]["slots_per_page"], 16);
    EXPECT_EQ(j["shader_inputs"]["atlas_mip"], 0);
    EXPECT_EQ(j["shader_inputs"]["atlas_gutter_x"], kAtlasGutter);
    EXPECT_EQ(j["shader_inputs"]["atlas_width"], 40);
    EXPECT_EQ(j["shader_inputs"]["atlas5"], "ecoat_atlas_5.exr");
    // Slot 70 is on page 4, local 6: column 2, row 1.
    auto page = OIIO::ImageInput::open((dir / "pack" / "ecoat_atlas_4.exr").string());
    ASSERT_TRUE(page);
    std::vector<float> px(40 * 40 * 3);
    ASSERT_TRUE(page->read_image(0, 0, 0, 3, OIIO::TypeDesc::FLOAT, px.data()));
    int x = 5, y = 2, ax = 2 * 10 + kAtlasGutter + x, ay = 1 * 10 + kAtlasGutter + y;
    EXPECT_EQ(px[(size_t(ay) * 40 + ax) * 3], r.texel(70, x, y)[0]);
}

// The pages are read back for their records on a thread of their own, while
// the next page is written: each record must still be its own file's, whole.
TEST(Pack, EveryPagesRecordIsItsWholeFile)
{
    fs::path dir = test::temp_dir("pack_records");
    Dataset d = test::numbered_dataset(Representation::bivariate_isotropic, 8);
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    PackOptions small;
    small.page_size = 40;  // 6 pages (ManyImagesGoToSeveralPagesReadPageByPage)
    ASSERT_TRUE(pack_dataset_file((dir / "d.exr").string(), (dir / "pack").string(), {}, small).ok());
    std::ifstream f(dir / "pack" / "ecoat_pack.json");
    nlohmann::json j = nlohmann::json::parse(f);
    ASSERT_EQ(j["atlas_pages"].size(), 6u);
    for (const auto& page : j["atlas_pages"]) {
        const std::string name = page.get<std::string>();
        // The file read in one piece and hashed at once, not block by block
        // as the pack reads it back.
        std::ifstream in(dir / "pack" / name, std::ios::binary);
        const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        OIIO::SHA1 sha;
        sha.append(bytes.data(), bytes.size());
        const auto& record = j["files"][name];
        EXPECT_EQ(record["bytes"], bytes.size()) << name;
        EXPECT_EQ(record["sha1"], OIIO::Strutil::lower(sha.digest())) << name;
    }
}

TEST(Pack, TooManyPagesAreRefusedWithTheReason)
{
    fs::path dir = test::temp_dir("pack_too_many");
    Dataset d = test::numbered_dataset(Representation::bivariate_isotropic, 8);
    PackOptions tiny;
    tiny.page_size = 20;  // 4 tiles (10 px with their gutters) a page: 21 pages
    Status s = pack_dataset(d, (dir / "pack").string(), "", {}, tiny);
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.error().find("more than the 16"), std::string::npos) << s.error();
}

namespace {

std::string slurp(const fs::path& p)
{
    std::ifstream f(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

}  // namespace

TEST(Pack, WhatIsNotAPackIsNeverReplaced)
{
    fs::path dir = test::temp_dir("pack_refused");
    Dataset d = test::numbered_dataset();
    // A folder of the user's files, a plain file, and the folder itself as "dir/.".
    fs::create_directories(dir / "user");
    std::ofstream(dir / "user" / "notes.txt") << "mine";
    std::ofstream(dir / "plain") << "mine too";
    for (const fs::path& out : {dir / "user", dir / "plain", dir / "user" / ".", dir / "."}) {
        Status s = pack_dataset(d, out.string(), "");
        ASSERT_FALSE(s.ok()) << out;
        EXPECT_NE(s.error().find(out.string()), std::string::npos) << s.error();
    }
    EXPECT_EQ(slurp(dir / "user" / "notes.txt"), "mine");
    EXPECT_EQ(slurp(dir / "plain"), "mine too");
    // Nothing ecoat wrote is left beside them.
    for (const auto& e : fs::directory_iterator(dir))
        EXPECT_EQ(e.path().filename().string().rfind(".partial", 0), std::string::npos) << e.path();
}

TEST(Pack, AnEarlierPackIsReplacedAndItsExtraFilesKept)
{
    fs::path dir = test::temp_dir("pack_replaced");
    Dataset d = test::numbered_dataset(Representation::bivariate_isotropic, 8);
    PackOptions small;
    small.page_size = 32;  // 6 pages
    ASSERT_TRUE(pack_dataset(d, (dir / "pack").string(), "", {}, small).ok());
    ASSERT_TRUE(fs::exists(dir / "pack" / "ecoat_atlas_5.exr"));
    // Replaced by one page: the old pages go with the old pack.
    Status again = pack_dataset(d, (dir / "pack").string(), "");
    ASSERT_TRUE(again.ok()) << again.error();
    EXPECT_TRUE(fs::exists(dir / "pack" / "ecoat_atlas_0.exr"));
    EXPECT_FALSE(fs::exists(dir / "pack" / "ecoat_atlas_5.exr"));
    int entries = 0;
    for (const auto& e : fs::directory_iterator(dir)) {
        EXPECT_EQ(e.path().filename(), "pack");
        ++entries;
    }
    EXPECT_EQ(entries, 1);
    // A pack the user added a file to is no longer only ecoat's: refused, kept.
    std::ofstream(dir / "pack" / "notes.txt") << "mine";
    EXPECT_FALSE(pack_dataset(d, (dir / "pack").string(), "").ok());
    EXPECT_EQ(slurp(dir / "pack" / "notes.txt"), "mine");
    EXPECT_TRUE(fs::exists(dir / "pack" / "ecoat_pack.json"));
}
