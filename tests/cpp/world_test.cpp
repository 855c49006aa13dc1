// The world's light table (world.h): its mean estimates integrals over the
// world, it puts its directions where the world is bright, follows the
// Mapping rotation, and names a bad image.
#include "ecoat/world.h"

#include <OpenImageIO/imagebuf.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>

#include "test_util.h"

namespace ecoat {
namespace {

namespace fs = std::filesystem;

// A black equirectangular image with one bright patch around image pixel (x, y).
std::string spot_image(const fs::path& dir, int x, int y, float value = 1000.f)
{
    OIIO::ImageBuf img(OIIO::ImageSpec(128, 64, 3, OIIO::TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            const float v[3] = {value, value, value};
            img.setpixel(x + dx, y + dy, v, 3);
        }
    const std::string path = (dir / "spot.exr").string();
    EXPECT_TRUE(img.write(path));
    return path;
}

// Cycles' equirectangular direction of image coordinates (u, v), v = 1 at the top.
Vec3 image_direction(double u, double v)
{
    const double phi = (0.5 - u) * 2.0 * kPi, theta = (1.0 - v) * kPi;
    return spherical_direction(theta, phi);
}

// Tolerance 1%: 4096 stratified samples of a smooth integrand.
TEST(World, UniformWorldLightsAPlaneWithPiTimesItsRadiance)
{
    WorldOptions o;
    o.color = Rgb{1.f, 0.5f, 0.25f};
    o.strength = 2.0;
    auto s = world_samples(o);
    ASSERT_TRUE(s.ok()) << s.error();
    double e[3] = {0, 0, 0};
    for (const WorldSample& w : *s) {
        const double c = std::max(0.0, w.direction.z);
        e[0] += c * w.weight.r;
        e[1] += c * w.weight.g;
        e[2] += c * w.weight.b;
    }
    const double n = double(s->size());
    EXPECT_NEAR(e[0] / n, 2.0 * kPi, 0.01 * 2.0 * kPi);
    EXPECT_NEAR(e[1] / n, 1.0 * kPi, 0.01 * kPi);
    EXPECT_NEAR(e[2] / n, 0.5 * kPi, 0.01 * 0.5 * kPi);
}

// A small bright patch: most directions go to it, and the table's mean is the
// world's power (integral of L over the sphere) within 2%.
TEST(World, DirectionsGoWhereTheWorldIsBrightAndFollowTheRotation)
{
    fs::path dir = test::temp_dir("world_spot");
    WorldOptions o;
    o.image = spot_image(dir, 32, 20);
    o.resolution = 64;
    const Vec3 spot = image_direction(32.5 / 128.0, 1.0 - 20.5 / 64.0);
    for (double turn : {0.0, kPi / 2.0}) {
        o.rotation = {0.0, 0.0, turn};
        auto s = world_samples(o);
        ASSERT_TRUE(s.ok()) << s.error();
        // The image is read at R d: the patch lies at R^-1 spot in the world.
        const Vec3 at{std::cos(-turn) * spot.x - std::sin(-turn) * spot.y,
                      std::sin(-turn) * spot.x + std::cos(-turn) * spot.y, spot.z};
        int near = 0;
        double power = 0.0;
        for (const WorldSample& w : *s) {
            if (dot(w.direction, at) > std::cos(6.0 * kDegToRad)) ++near;
            power += w.weight.g;
        }
        EXPECT_GT(near, int(0.85 * double(s->size()))) << "turn " << turn;
        // The patch: 3 x 3 source pixels of 1000, each 2 pi / 128 wide and
        // pi / 64 tall at its elevation.
        double expected = 0.0;
        for (int y = 19; y <= 21; ++y)
            expected += 3.0 * 1000.0 * (2.0 * kPi / 128.0) *
                        (std::cos(kPi * y / 64.0) - std::cos(kPi * (y + 1) / 64.0));
        EXPECT_NEAR(power / double(s->size()), expected, 0.02 * expected);
    }
}

// The map holds, in the image's direction of each table entry (R d, d the
// entry's world direction), the radiance and pdf that make that entry's
// weight (L / pdf), within 1e-4 relative for >= 99.9% of the entries (float
// rounding at texel edges), rotated or not; a wrong rotation puts the entries
// where the map is dark (~0%). Its pdf integrates to 1 over the sphere
// (within 0.5%: the pdf constant per texel).
TEST(World, TheMapHoldsEachTableEntrysRadianceAndPdf)
{
    fs::path dir = test::temp_dir("world_map");
    WorldOptions o;
    o.image = spot_image(dir, 40, 22);
    o.resolution = 64;
    for (Vec3 rotation : {Vec3{}, Vec3{0.3, -0.2, 2.0}}) {
        o.rotation = rotation;
        auto light = world_light(o);
        ASSERT_TRUE(light.ok()) << light.error();
        const WorldMap& m = light->map;
        ASSERT_EQ(m.width, 128);
        ASSERT_EQ(m.height, 64);
        auto texel = [&](Vec3 world) {
            const Vec3 d = rotate_z(rotate_y(rotate_x(world, rotation.x), rotation.y), rotation.z);
            double u = 0.5 - std::atan2(d.y, d.x) / (2.0 * kPi);
            u -= std::floor(u);
            const int x = std::min(m.width - 1, int(u * m.width));
            const int y = std::min(m.height - 1, int(std::acos(std::clamp(d.z, -1.0, 1.0)) / kPi * m.height));
            return &m.rgba[(size_t(y) * m.width + x) * 4];
        };
        int agree = 0;
        for (const WorldSample& w : light->samples) {
            const float* t = texel(w.direction);
            if (std::abs(t[1] / t[3] - w.weight.g) <= 1e-4 * w.weight.g) ++agree;
        }
        EXPECT_GE(agree, int(0.999 * double(light->samples.size()))) << "rotation z " << rotation.z;
        double total = 0.0;
        for (int y = 0; y < m.height; ++y)
            for (int x = 0; x < m.width; ++x)
                total += m.rgba[(size_t(y) * m.width + x) * 4 + 3] * (2.0 * kPi / m.width) *
                         (std::cos(kPi * y / m.height) - std::cos(kPi * (y + 1) / m.height));
        EXPECT_NEAR(total, 1.0, 0.005) << "rotation z " << rotation.z;
    }
}

TEST(World, ABadImageIsNamed)
{
    fs::path dir = test::temp_dir("world_bad");
    WorldOptions o;
    o.image = (dir / "missing.hdr").string();
    auto missing = world_samples(o);
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.error().find("missing.hdr"), std::string::npos) << missing.error();

    OIIO::ImageBuf img(OIIO::ImageSpec(16, 8, 3, OIIO::TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
    const float nan[3] = {std::numeric_limits<float>::quiet_NaN(), 0.f, 0.f};
    img.setpixel(3, 3, nan, 3);
    ASSERT_TRUE(img.write((dir / "nan.exr").string()));
    o.image = (dir / "nan.exr").string();
    auto bad = world_samples(o);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().find("nan.exr"), std::string::npos) << bad.error();
    EXPECT_NE(bad.error().find("NaN"), std::string::npos) << bad.error();

    // A channel type OpenEXR does not define: refused by name, not an abort
    // inside OpenImageIO.
    test::write_bytes(dir / "forged.exr", test::with_channel_type(dir / "nan.exr", 3));
    o.image = (dir / "forged.exr").string();
    auto forged = world_samples(o);
    ASSERT_FALSE(forged.ok());
    EXPECT_NE(forged.error().find("pixel type 3"), std::string::npos) << forged.error();

    fs::path text = dir / "notes.hdr";
    std::ofstream(text) << "not an image";
    o.image = text.string();
    auto unreadable = world_samples(o);
    ASSERT_FALSE(unreadable.ok());
    EXPECT_NE(unreadable.error().find("notes.hdr"), std::string::npos) << unreadable.error();
}

}  // namespace
}  // namespace ecoat
