#include "ecoat/coating_model.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace ecoat;

TEST(CoatingModel, LambertIsOneOverPiAboveTheSurface)
{
    auto m = make_coating_model("lambert");
    ASSERT_TRUE(m.ok());
    for (double t : {0.0, 30.0, 74.0}) {
        Rgb c = (*m)->brdf(0.3, 0.7, direction_deg(t, 10), direction_deg(45, 200));
        EXPECT_FLOAT_EQ(c.r, float(1.0 / kPi));
        EXPECT_FLOAT_EQ(c.b, float(1.0 / kPi));
    }
    Rgb below = (*m)->brdf(0.3, 0.7, Vec3{0, 0.5, -0.5}, direction_deg(45, 0));
    EXPECT_EQ(below.r, 0.f);
}

TEST(CoatingModel, MetallicIsDeterministicPerSeedAndSparkles)
{
    auto a = make_coating_model("metallic", 11), b = make_coating_model("metallic", 11),
         c = make_coating_model("metallic", 12);
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    Vec3 wi = direction_deg(35, 0), wv = direction_deg(20, 180);
    int differ = 0;
    double lo = 1e30, hi = 0;
    for (int k = 0; k < 400; ++k) {
        double u = (k % 20 + 0.5) / 20, v = (k / 20 + 0.5) / 20;
        Rgb x = (*a)->brdf(u, v, wi, wv), y = (*b)->brdf(u, v, wi, wv), z = (*c)->brdf(u, v, wi, wv);
        EXPECT_EQ(x.r, y.r);
        EXPECT_TRUE(std::isfinite(x.r) && x.r >= 0.f);
        differ += x.r != z.r;
        lo = std::min(lo, double(x.g));
        hi = std::max(hi, double(x.g));
    }
    EXPECT_GT(differ, 100);
    EXPECT_GT(hi, 20.0 * lo);  // glints: some pixels far brighter than others
}

TEST(CoatingModel, MetallicTileWraps)
{
    auto m = make_coating_model("metallic", 3);
    ASSERT_TRUE(m.ok());
    Vec3 wi = direction_deg(30, 10), wv = direction_deg(30, 190);
    Rgb a = (*m)->brdf(0.25, 0.75, wi, wv), b = (*m)->brdf(1.25, -0.25, wi, wv);
    EXPECT_FLOAT_EQ(a.r, b.r);
}

TEST(CoatingModel, UnknownPresetNamesTheAllowedOnes)
{
    auto m = make_coating_model("chrome");
    ASSERT_FALSE(m.ok());
    EXPECT_NE(m.error().find("metallic"), std::string::npos);
}
