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

// The ggx preset is Cycles' Glossy BSDF (GGX). At roughness 1 (alpha 1) its
// D is 1/pi whatever the half vector and Lambda(theta) = (1/cos theta - 1)/2,
// a closed form that does not go through the half vector at all.
TEST(GgxPreset, MatchesTheClosedFormAtRoughnessOne)
{
    auto m = make_coating_model("ggx", 1, {{"roughness", "1"}, {"color", "0.5,1,2"}});
    ASSERT_TRUE(m.ok()) << m.error();
    for (double ti : {0.0, 20.0, 50.0, 80.0})
        for (double tv : {0.0, 35.0, 70.0})
            for (double pv : {0.0, 90.0, 200.0}) {
                const double ci = std::cos(ti * kPi / 180), cv = std::cos(tv * kPi / 180);
                const double g2 = 1.0 / (1.0 + 0.5 * (1 / ci - 1) + 0.5 * (1 / cv - 1));
                const double f = (1.0 / kPi) * g2 / (4 * ci * cv);
                Rgb c = (*m)->brdf(0.5, 0.5, direction_deg(ti, 0.0), direction_deg(tv, pv));
                EXPECT_NEAR(c.g, f, 1e-5 * f) << ti << " " << tv << " " << pv;
                EXPECT_NEAR(c.r, 0.5 * f, 1e-5 * f);
                EXPECT_NEAR(c.b, 2.0 * f, 1e-5 * f);
            }
    EXPECT_EQ((*m)->brdf(0.5, 0.5, direction_deg(100, 0), direction_deg(0, 0)).g, 0.0f);  // below the surface
}

// Energy: a single-scattering GGX lobe without Fresnel reflects a little less
// than all the light at normal incidence (about 0.95 at roughness 0.5), never more.
TEST(GgxPreset, ReflectsAtMostWhatArrives)
{
    auto m = make_coating_model("ggx", 1, {{"roughness", "0.5"}});
    ASSERT_TRUE(m.ok()) << m.error();
    double albedo = 0.0;
    const int n = 400;  // midpoint rule in (cos theta, phi): the cosine weight is the measure
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < 64; ++j) {
            const double mu = (i + 0.5) / n, phi = 360.0 * (j + 0.5) / 64;
            const Vec3 wi = direction_deg(std::acos(mu) * 180 / kPi, phi);
            albedo += (*m)->brdf(0.5, 0.5, wi, direction_deg(0, 0)).g * mu * (1.0 / n) * (2 * kPi / 64);
        }
    EXPECT_GT(albedo, 0.85);
    EXPECT_LE(albedo, 1.0);
}

TEST(GgxPreset, RefusesBadParameters)
{
    for (const auto& [key, value] : std::vector<std::pair<std::string, std::string>>{{"roughness", "0"},
                                                                                     {"roughness", "1.5"},
                                                                                     {"roughness", "x"},
                                                                                     {"color", "1,2"},
                                                                                     {"color", "-1,0,0"},
                                                                                     {"coverage", "0.5"}}) {
        auto m = make_coating_model("ggx", 1, {{key, value}});
        EXPECT_FALSE(m.ok()) << key << "=" << value;
        EXPECT_NE(m.error().find(key), std::string::npos) << m.error();
    }
}
