#include <gtest/gtest.h>

#include <cmath>

#include "ecoat/analysis.h"
#include "ecoat/coating_model.h"
#include "ecoat/lookup.h"

using namespace ecoat;

namespace {

constexpr double kPixelMm = 25.4 / 350.0;  // the paper's 350 DPI

double lifetime(const char* preset, std::uint64_t seed = 1)
{
    auto m = make_coating_model(preset, seed);
    EXPECT_TRUE(m.ok()) << m.error();
    double pixel = kPixelMm / (*m)->tile_size_mm();
    ModelEvaluator ev(*m, pixel);
    return lifetime_sweep(ev, pixel, 24).median_lifetime_deg;
}

}  // namespace

// SPEC §6: a high-contrast pixel (camera at 45 degrees, light sweeping the
// plane in 1 degree steps) stays lit for 5 to 10 degrees; wider for the large
// polychromatic flakes than for the fine ones.
TEST(PhysicalModel, PixelLifetimeMatchesThePaper)
{
    double silverdollar = lifetime("silverdollar"), utp = lifetime("utp"), poly = lifetime("polychromatic");
    std::printf(
        "lifetime (median of the 16 highest-contrast pixels): silverdollar %.2f, utp %.2f, "
        "polychromatic %.2f degrees\n",
        silverdollar, utp, poly);
    for (double t : {silverdollar, utp, poly}) {
        EXPECT_GE(t, 5.0);
        EXPECT_LE(t, 10.0);
    }
    EXPECT_GT(poly, silverdollar);
    EXPECT_GT(poly, utp);
}

TEST(PhysicalModel, DeterministicForASeedAndSeamless)
{
    for (const char* preset : {"vmp", "silverdollar", "utp", "polychromatic", "pearl"}) {
        auto a = make_coating_model(preset, 5), b = make_coating_model(preset, 5),
             c = make_coating_model(preset, 6);
        Vec3 wi = direction_deg(40, 10), wv = direction_deg(30, 200);
        int differ = 0;
        for (int k = 0; k < 200; ++k) {
            double u = (k % 20 + 0.5) / 20, v = (k / 20 + 0.5) / 10;
            Rgb x = (*a)->brdf(u, v, wi, wv);
            EXPECT_EQ(x.g, (*b)->brdf(u, v, wi, wv).g);
            EXPECT_EQ(x.g, (*a)->brdf(u + 1.0, v - 2.0, wi, wv).g) << preset;  // the tile wraps
            EXPECT_TRUE(std::isfinite(x.r) && x.r >= 0.f);
            differ += x.g != (*c)->brdf(u, v, wi, wv).g;
        }
        EXPECT_GT(differ, 20) << preset;
    }
}

TEST(PhysicalModel, WithoutFlakesTheBinderShowsThroughTheCoat)
{
    auto bare = make_coating_model("silverdollar", 1, {{"coverage", "0"}, {"binder", "0.5,0.5,0.5"}});
    ASSERT_TRUE(bare.ok()) << bare.error();
    // Away from the highlight: transmission in and out, divided by ior^2.
    Vec3 wi = direction_deg(0, 0), wv = direction_deg(60, 180);
    double f0 = std::pow(0.5 / 2.5, 2);  // normal incidence, n = 1.5
    Rgb c = (*bare)->brdf(0.3, 0.3, wi, wv);
    EXPECT_GT(c.g, 0.5 / kPi * (1 - f0) * 0.8 / 2.25);
    EXPECT_LT(c.g, 0.5 / kPi * (1 - f0) / 2.25 + 1e-3);
}

TEST(PhysicalModel, DiffractiveFlakesSplitLightByWavelength)
{
    // A flat, full-coverage grating lit from the normal: its first orders
    // leave at sin(theta) = n lambda / (n_binder period) out of the coat,
    // farther from the normal for red (610 nm, ~26 degrees) than for blue
    // (465 nm, ~19 degrees).
    auto m = make_coating_model("polychromatic", 3, {{"tilt_sigma_deg", "0"}, {"coverage", "1"}});
    ASSERT_TRUE(m.ok());
    double best_r = -1, best_b = -1, at_r = 0, at_b = 0;
    for (double t = 8; t <= 60; t += 0.5)
        for (double p = 0; p < 360; p += 2) {
            Rgb c = (*m)->brdf(0.41, 0.37, direction_deg(0, 0), direction_deg(t, p));
            if (c.r > best_r) best_r = c.r, at_r = t;
            if (c.b > best_b) best_b = c.b, at_b = t;
        }
    EXPECT_NEAR(at_r, 25.8, 2.5);
    EXPECT_NEAR(at_b, 19.4, 2.5);
}

TEST(PhysicalModel, InterferenceColourShiftsWithAngle)
{
    auto m = make_coating_model("pearl", 1, {{"tilt_sigma_deg", "0"}, {"coverage", "1"}});
    ASSERT_TRUE(m.ok());
    Rgb near = (*m)->brdf(0.5, 0.5, direction_deg(5, 0), direction_deg(5, 180));
    Rgb far = (*m)->brdf(0.5, 0.5, direction_deg(65, 0), direction_deg(65, 180));
    double hue_near = near.r / (near.r + near.g + near.b), hue_far = far.r / (far.r + far.g + far.b);
    EXPECT_GT(std::fabs(hue_near - hue_far), 0.02) << hue_near << " " << hue_far;
}

TEST(PhysicalModel, BadParametersAreNamed)
{
    auto a = make_coating_model("utp", 1, {{"flake_sizes", "3"}});
    ASSERT_FALSE(a.ok());
    EXPECT_NE(a.error().find("flake_size_um"), std::string::npos) << a.error();  // the allowed set
    auto b = make_coating_model("utp", 1, {{"coverage", "1.5"}});
    ASSERT_FALSE(b.ok());
    EXPECT_NE(b.error().find("coverage=1.5"), std::string::npos) << b.error();
    auto c = make_coating_model("utp", 1, {{"type", "glitter"}});
    ASSERT_FALSE(c.ok());
    auto d = make_coating_model("lambert", 1, {{"coverage", "0.5"}});
    ASSERT_FALSE(d.ok());
}

TEST(Metrics, Pu21EncodesTheDisplayRange)
{
    EXPECT_NEAR(pu21_encode(100.0), 256.0, 1.0);  // 100 cd/m^2 to about 256
    EXPECT_GT(pu21_encode(1000.0), pu21_encode(100.0));
    EXPECT_EQ(pu21_encode(1e6), pu21_encode(10000.0));  // clamped
    double last = -1;
    for (double y = 0.005; y < 10000; y *= 1.5) {
        EXPECT_GT(pu21_encode(y), last);
        last = pu21_encode(y);
    }
}

TEST(Metrics, PsnrOfNoiseFallsWithItsSize)
{
    std::vector<float> ref(300), small(300), big(300);
    for (size_t k = 0; k < ref.size(); ++k) {
        ref[k] = 0.2f + 0.001f * float(k);
        small[k] = ref[k] * (k % 2 ? 1.001f : 0.999f);
        big[k] = ref[k] * (k % 2 ? 1.1f : 0.9f);
    }
    EXPECT_TRUE(std::isinf(psnr(ref, ref)));
    EXPECT_GT(psnr(small, ref), psnr(big, ref) + 30.0);  // 100x the error: 40 dB
    EXPECT_GT(pu21_psnr(small, ref), pu21_psnr(big, ref) + 30.0);
    EXPECT_GT(pu21_psnr(small, ref), 45.0);
}
