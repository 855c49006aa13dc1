#include "ecoat/dataset.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

#include <Imath/half.h>
#include <filesystem>
#include <fstream>

#include "test_util.h"

using namespace ecoat;
namespace fs = std::filesystem;

namespace {

bool contains(const std::string& s, const std::string& part)
{
    return s.find(part) != std::string::npos;
}

// Rewrites a dataset's header through OpenImageIO with one attribute changed.
void rewrite_with(const fs::path& from, const fs::path& to, const std::string& name, int value)
{
    OIIO::ImageBuf buf(from.string());
    ASSERT_TRUE(buf.read());
    buf.specmod().attribute(name, value);
    ASSERT_TRUE(buf.write(to.string()));
}

}  // namespace

TEST(Dataset, RoundTripKeepsHeaderAndTexelsToHalfPrecision)
{
    fs::path dir = test::temp_dir("dataset_roundtrip");
    Dataset d = test::numbered_dataset();
    d.header.tile_size_mm = 4.5;
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    auto r = read_dataset((dir / "d.exr").string());
    ASSERT_TRUE(r.ok()) << r.error();
    EXPECT_EQ(r->slot_count(), 83);
    EXPECT_EQ(r->header.tile_width, 4);
    EXPECT_DOUBLE_EQ(r->header.tile_size_mm, 4.5);
    EXPECT_EQ(r->header.plan.representation, Representation::bivariate_isotropic);
    EXPECT_EQ(r->header.source, "test");
    ASSERT_EQ(r->texels.size(), d.texels.size());
    for (size_t k = 0; k < d.texels.size(); ++k)
        ASSERT_EQ(r->texels[k], float(Imath::half(d.texels[k]))) << k;
    // Nothing but the dataset is left in the folder (the temporary was renamed).
    EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
}

TEST(Dataset, MissingFileIsNamed)
{
    auto r = read_dataset("/nonexistent/coat.exr");
    ASSERT_FALSE(r.ok());
    EXPECT_TRUE(contains(r.error(), "/nonexistent/coat.exr"));
    EXPECT_TRUE(contains(r.error(), "not found"));
}

TEST(Dataset, TruncatedFileIsRefused)
{
    fs::path dir = test::temp_dir("dataset_truncated");
    Dataset d = test::numbered_dataset(Representation::bivariate_isotropic, 16);
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    auto size = fs::file_size(dir / "d.exr");
    fs::copy_file(dir / "d.exr", dir / "t.exr");
    fs::resize_file(dir / "t.exr", size / 2);
    auto r = read_dataset((dir / "t.exr").string());
    ASSERT_FALSE(r.ok());
    EXPECT_TRUE(contains(r.error(), "t.exr")) << r.error();
}

TEST(Dataset, PlainImageIsNotADataset)
{
    fs::path dir = test::temp_dir("dataset_plain");
    OIIO::ImageBuf img(OIIO::ImageSpec(8, 8, 3, OIIO::TypeDesc::HALF));
    ASSERT_TRUE(img.write((dir / "plain.exr").string()));
    auto r = read_dataset((dir / "plain.exr").string());
    ASSERT_FALSE(r.ok());
    EXPECT_TRUE(contains(r.error(), "not an ecoat dataset")) << r.error();
}

TEST(Dataset, InconsistentHeaderIsRefused)
{
    fs::path dir = test::temp_dir("dataset_inconsistent");
    Dataset d = test::numbered_dataset();
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());

    rewrite_with(dir / "d.exr", dir / "slots.exr", "ecoat:slot_count", 80);
    auto a = read_dataset((dir / "slots.exr").string());
    ASSERT_FALSE(a.ok());
    EXPECT_TRUE(contains(a.error(), "80 images")) << a.error();

    rewrite_with(dir / "d.exr", dir / "version.exr", "ecoat:format_version", 9);
    auto b = read_dataset((dir / "version.exr").string());
    ASSERT_FALSE(b.ok());
    EXPECT_TRUE(contains(b.error(), "format version 9")) << b.error();

    rewrite_with(dir / "d.exr", dir / "tile.exr", "ecoat:tile_width", 5);
    auto c = read_dataset((dir / "tile.exr").string());
    ASSERT_FALSE(c.ok());
    EXPECT_TRUE(contains(c.error(), "expected")) << c.error();
}

TEST(Dataset, NanPixelIsNamed)
{
    fs::path dir = test::temp_dir("dataset_nan");
    Dataset d = test::numbered_dataset();
    d.texel(5, 2, 1)[1] = std::nanf("");
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    auto r = read_dataset((dir / "d.exr").string());
    ASSERT_FALSE(r.ok());
    EXPECT_TRUE(contains(r.error(), "image 5 pixel (2, 1)")) << r.error();
}

TEST(Dataset, FailedWriteLeavesNothing)
{
    Dataset d = test::numbered_dataset();
    Status s = write_dataset(d, "/nonexistent-folder/d.exr");
    ASSERT_FALSE(s.ok());
    EXPECT_TRUE(contains(s.error(), "/nonexistent-folder/d.exr"));
    EXPECT_FALSE(fs::exists("/nonexistent-folder"));
}

TEST(Dataset, FillFromModelSamplesTexelCentres)
{
    Dataset d = test::synth_dataset("metallic", 4, 8);
    auto m = make_coating_model("metallic", 4);
    for (int s : {0, 17, 82}) {
        const Sample& smp = d.plan.samples[s];
        Rgb c = (*m)->brdf((3 + 0.5) / 8, (5 + 0.5) / 8, direction_deg(smp.theta_i, smp.phi_i),
                           direction_deg(smp.theta_v, smp.phi_v));
        EXPECT_EQ(d.texel(s, 3, 5)[0], c.r);
    }
}
