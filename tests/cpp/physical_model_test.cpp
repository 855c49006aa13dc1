#include <gtest/gtest.h>

#include <cmath>

#include "ecoat/analysis.h"
#include "ecoat/coating_model.h"
#include "ecoat/lookup.h"

using namespace ecoat;

namespace {

constexpr double kPixelMm = 25.4 / 350.0;  // the paper's 350 DPI

LifetimeSweep sweep(const char* preset, std::uint64_t seed = 1)
{
    auto m = make_coating_model(preset, seed);
    EXPECT_TRUE(m.ok()) << m.error();
    double pixel = kPixelMm / (*m)->tile_size_mm();
    ModelEvaluator ev(*m, pixel);
    return lifetime_sweep(ev, pixel, 24);
}

}  // namespace

// docs/cli.md: a high-contrast pixel (camera at 45 degrees, light sweeping the
// plane in 1 degree steps) stays lit for 5 to 10 degrees; wider and smoother
// for the large polychromatic flakes than for the fine ones, whose peaks
// carry the shoulders of several flakes in one pixel.
TEST(PhysicalModel, PixelLifetimeMatchesThePaper)
{
    for (std::uint64_t seed : {1, 2}) {
        LifetimeSweep silverdollar = sweep("silverdollar", seed), utp = sweep("utp", seed),
                      poly = sweep("polychromatic", seed);
        std::printf(
            "seed %d, median of the 16 highest-contrast pixels: lifetime silverdollar %.2f, utp %.2f, "
            "polychromatic %.2f degrees; irregularity %.4f, %.4f, %.4f\n",
            int(seed), silverdollar.median_lifetime_deg, utp.median_lifetime_deg, poly.median_lifetime_deg,
            silverdollar.median_irregularity, utp.median_irregularity, poly.median_irregularity);
        for (const LifetimeSweep* s : {&silverdollar, &utp, &poly}) {
            EXPECT_GE(s->median_lifetime_deg, 5.0);
            EXPECT_LE(s->median_lifetime_deg, 10.0);
        }
        EXPECT_GT(poly.median_lifetime_deg, silverdollar.median_lifetime_deg);
        EXPECT_GT(poly.median_lifetime_deg, utp.median_lifetime_deg);
        // Smoother: at most two thirds of the fine flakes' departure from a clean bell.
        EXPECT_LT(poly.median_irregularity, 0.67 * silverdollar.median_irregularity);
        EXPECT_LT(poly.median_irregularity, 0.67 * utp.median_irregularity);
    }
}

TEST(Metrics, PeakIrregularityTellsACleanBellFromAShoulderedOne)
{
    std::vector<double> x, bell, shouldered, twin;
    for (double a = -80; a <= 80; a += 1.0) {
        auto g = [&](double at, double sigma) {
            return std::exp(-0.5 * (a - at) * (a - at) / (sigma * sigma));
        };
        x.push_back(a);
        bell.push_back(g(45, 3.0));
        shouldered.push_back(g(45, 2.0) + 0.45 * g(49, 1.5));  // a second flake lighting up nearby
        twin.push_back(g(45, 2.5) + g(10, 2.5));               // another order far away: not the peak's
    }
    PeakShape b = measure_peak(x, bell), s = measure_peak(x, shouldered), t = measure_peak(x, twin);
    EXPECT_NEAR(b.at_deg, 45.0, 1e-9);
    EXPECT_NEAR(b.width_deg, 2.3548 * 3.0, 0.1);  // FWHM of a Gaussian
    EXPECT_LT(b.irregularity, 0.005);
    EXPECT_GT(s.irregularity, 0.03);
    EXPECT_LT(t.irregularity, 0.01);
    EXPECT_EQ(measure_peak({}, {}).width_deg, 0.0);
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

// The paper's coatings, as the presets should look away from the highlight
// (light at 45 degrees, camera at 10 degrees opposite, 350 DPI pixels): VMP
// hardly sparkles, the others do, UTP with the highest contrast.
TEST(PhysicalModel, PresetsSparkleAsThePapersCoatingsDo)
{
    auto contrast = [](const char* preset) {
        auto m = make_coating_model(preset, 1);
        EXPECT_TRUE(m.ok());
        double pixel = kPixelMm / (*m)->tile_size_mm(), sum = 0.0, sq = 0.0;
        const int n = 40;
        for (int y = 0; y < n; ++y)
            for (int x = 0; x < n; ++x) {
                Rgb c = (*m)->brdf_pixel((x + 0.5) * pixel, (y + 0.5) * pixel, pixel, direction_deg(45, 0),
                                         direction_deg(10, 180));
                double l = 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b;
                sum += l;
                sq += l * l;
            }
        double mean = sum / (n * n);
        return std::sqrt(std::max(0.0, sq / (n * n) - mean * mean)) / mean;  // coefficient of variation
    };
    double vmp = contrast("vmp"), silverdollar = contrast("silverdollar"), utp = contrast("utp"),
           poly = contrast("polychromatic");
    std::printf("sparkle contrast (std / mean): vmp %.2f, silverdollar %.2f, utp %.2f, polychromatic %.2f\n",
                vmp, silverdollar, utp, poly);
    EXPECT_LT(vmp, 1.0);
    for (double c : {silverdollar, utp, poly}) EXPECT_GT(c, 3.0);
    EXPECT_GT(utp, 1.3 * silverdollar);
}

TEST(PhysicalModel, DiffractiveFlakesShowTheSecondOrderToo)
{
    // The same flat grating: the second order leaves at sin(theta) = 2 lambda /
    // period, 51.8 degrees for green (550 nm), beyond the first (23.1).
    auto m = make_coating_model("polychromatic", 3, {{"tilt_sigma_deg", "0"}, {"coverage", "1"}});
    ASSERT_TRUE(m.ok());
    double best = -1, at = 0, first = -1;
    for (double t = 35; t <= 70; t += 0.5)
        for (double p = 0; p < 360; p += 2) {
            double g = (*m)->brdf(0.41, 0.37, direction_deg(0, 0), direction_deg(t, p)).g;
            if (g > best) best = g, at = t;
        }
    for (double p = 0; p < 360; p += 2)
        first =
            std::max(first, double((*m)->brdf(0.41, 0.37, direction_deg(0, 0), direction_deg(23.1, p)).g));
    EXPECT_NEAR(at, std::asin(2 * 0.55 / 1.4) / kDegToRad, 2.5);
    EXPECT_GT(best, 0.05 * first);  // dimmer than the first order, but there
    EXPECT_LT(best, first);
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
