#include "ecoat/dataset.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

#include <Imath/half.h>
#include <filesystem>
#include <fstream>
#include <iterator>

#include <sys/stat.h>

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

// A PNG under a dataset's name never reaches libpng (which allocates a chunk
// at whatever size the file declares): only OpenEXR's reader opens datasets.
TEST(Dataset, AnotherFormatUnderAnExrNameIsRefusedByName)
{
    fs::path dir = test::temp_dir("dataset_png");
    OIIO::ImageBuf img(OIIO::ImageSpec(8, 8, 3, OIIO::TypeDesc::UINT8));
    ASSERT_TRUE(img.write((dir / "photo.png").string()));
    fs::copy_file(dir / "photo.png", dir / "photo.exr");
    auto r = read_dataset((dir / "photo.exr").string());
    ASSERT_FALSE(r.ok());
    EXPECT_TRUE(contains(r.error(), "photo.exr") && contains(r.error(), "not an OpenEXR file")) << r.error();
    std::ifstream f(dir / "photo.png", std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    auto m = DatasetReader::open_memory("memory.exr", bytes.data(), bytes.size());
    ASSERT_FALSE(m.ok());
    EXPECT_TRUE(contains(m.error(), "not an OpenEXR file")) << m.error();
}

// A channel list with a pixel type OpenEXR does not define (3): OpenImageIO
// asserts on it and aborts the process (found by the fuzzer), so the header
// walk refuses it by name first.
TEST(Dataset, AnUndefinedChannelPixelTypeIsRefusedByName)
{
    fs::path dir = test::temp_dir("dataset_pixel_type");
    Dataset d = test::numbered_dataset(Representation::bivariate_isotropic, 2);
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    const std::string bytes = test::with_channel_type(dir / "d.exr", 3);
    test::write_bytes(dir / "forged.exr", bytes);
    auto r = read_dataset((dir / "forged.exr").string());
    ASSERT_FALSE(r.ok());
    EXPECT_TRUE(contains(r.error(), "forged.exr") && contains(r.error(), "pixel type 3")) << r.error();
    auto m = DatasetReader::open_memory("memory.exr", bytes.data(), bytes.size());
    ASSERT_FALSE(m.ok());
    EXPECT_TRUE(contains(m.error(), "pixel type 3")) << m.error();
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

namespace {

// Rewrites a dataset's header with one attribute set to a value of any type.
template <class T>
void rewrite_with_value(const fs::path& from, const fs::path& to, const std::string& name, T value)
{
    OIIO::ImageBuf buf(from.string());
    ASSERT_TRUE(buf.read());
    buf.specmod().attribute(name, value);
    ASSERT_TRUE(buf.write(to.string()));
}

}  // namespace

TEST(Dataset, HeaderFaultsNameTheAttributeNotAnOption)
{
    fs::path dir = test::temp_dir("dataset_header_faults");
    Dataset d = test::numbered_dataset();
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    // A step that would hang the plan (90 000 samples) is refused by name.
    rewrite_with_value(dir / "d.exr", dir / "step.exr", "ecoat:step_theta_h", 0.001f);
    auto a = read_dataset((dir / "step.exr").string());
    ASSERT_FALSE(a.ok());
    EXPECT_TRUE(contains(a.error(), "step.exr': header attribute ecoat:step_theta_h = 0.001")) << a.error();
    EXPECT_FALSE(contains(a.error(), "option")) << a.error();
    // A wrong type is a wrong type, not a missing attribute.
    rewrite_with_value(dir / "d.exr", dir / "type.exr", "ecoat:tile_width", std::string("4"));
    auto b = read_dataset((dir / "type.exr").string());
    ASSERT_FALSE(b.ok());
    EXPECT_TRUE(contains(b.error(), "ecoat:tile_width is a string, expected an int")) << b.error();
    EXPECT_FALSE(contains(b.error(), "lacks")) << b.error();
}

TEST(Dataset, ANonFiniteSpecularLobeIsRefused)
{
    fs::path dir = test::temp_dir("dataset_lobe");
    Dataset d = test::numbered_dataset(Representation::btf, 2);
    d.header.specular.enabled = true;
    d.header.specular.k = 1.0;
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    ASSERT_TRUE(read_dataset((dir / "d.exr").string()).ok());
    for (float bad : {std::nanf(""), INFINITY, -50.f}) {
        rewrite_with_value(dir / "d.exr", dir / "bad.exr", "ecoat:specular_color_g", bad);
        auto r = read_dataset((dir / "bad.exr").string());
        ASSERT_FALSE(r.ok()) << bad;
        EXPECT_TRUE(contains(r.error(), "ecoat:specular_color_g")) << r.error();
    }
}

TEST(Dataset, OnlyRegularFilesAreOpened)
{
    fs::path dir = test::temp_dir("dataset_special");
    // A FIFO would block the open for ever, /dev/zero never end.
    ASSERT_EQ(::mkfifo((dir / "fifo.exr").c_str(), 0600), 0);
    for (const fs::path& p : {dir / "fifo.exr", fs::path("/dev/zero"), dir}) {
        auto r = read_dataset(p.string());
        ASSERT_FALSE(r.ok()) << p;
        EXPECT_TRUE(contains(r.error(), p.string())) << r.error();
        EXPECT_TRUE(contains(r.error(), "a dataset is an OpenEXR file")) << r.error();
    }
}

TEST(Dataset, NonRgbOrNonFloatPixelsAreRefused)
{
    fs::path dir = test::temp_dir("dataset_pixels");
    Dataset d = test::numbered_dataset();
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    OIIO::ImageBuf buf((dir / "d.exr").string());
    ASSERT_TRUE(buf.read());
    // X, Y, Z are not read as R, G, B.
    OIIO::ImageBuf xyz = buf;
    xyz.specmod().channelnames = {"X", "Y", "Z"};
    ASSERT_TRUE(xyz.write((dir / "xyz.exr").string()));
    auto a = read_dataset((dir / "xyz.exr").string());
    ASSERT_FALSE(a.ok());
    EXPECT_TRUE(contains(a.error(), "X, Y, Z")) << a.error();
    // UINT pixels are refused, not read as tiny floats.
    ASSERT_TRUE(buf.write((dir / "uint.exr").string(), OIIO::TypeDesc::UINT));
    auto b = read_dataset((dir / "uint.exr").string());
    ASSERT_FALSE(b.ok());
    EXPECT_TRUE(contains(b.error(), "uint")) << b.error();
}

TEST(Dataset, ReadsTheSameFromMemory)
{
    fs::path dir = test::temp_dir("dataset_memory");
    Dataset d = test::numbered_dataset();
    ASSERT_TRUE(write_dataset(d, (dir / "d.exr").string()).ok());
    std::ifstream f(dir / "d.exr", std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    auto from_file = read_dataset((dir / "d.exr").string());
    auto reader = DatasetReader::open_memory("memory.exr", bytes.data(), bytes.size());
    ASSERT_TRUE(from_file.ok() && reader.ok()) << reader.error();
    std::vector<float> texels;
    ASSERT_TRUE(reader->read_slots(0, reader->layout().slot_count(), texels).ok());
    EXPECT_EQ(texels, from_file->texels);  // exact: the same half values
    // Cut short in memory: refused, named.
    auto cut = DatasetReader::open_memory("cut.exr", bytes.data(), bytes.size() / 3);
    if (cut)
        EXPECT_FALSE(cut->read_slots(0, cut->layout().slot_count(), texels).ok());
    else
        EXPECT_TRUE(contains(cut.error(), "cut.exr")) << cut.error();
}
