#include "ecoat/angles.h"

#include <gtest/gtest.h>

#include <random>

using namespace ecoat;

namespace {

Vec3 random_upper_direction(std::mt19937& rng)
{
    std::uniform_real_distribution<double> u(0.0, 1.0);
    // Uniform over the hemisphere: cos(theta) uniform.
    double z = u(rng), phi = 2.0 * kPi * u(rng);
    double r = std::sqrt(1.0 - z * z);
    return {r * std::cos(phi), r * std::sin(phi), z};
}

double angle_between(Vec3 a, Vec3 b)
{
    return std::acos(std::clamp(dot(normalize(a), normalize(b)), -1.0, 1.0));
}

}  // namespace

TEST(Angles, SphericalRoundTrip)
{
    for (double theta : {0.0, 10.0, 45.0, 89.0})
        for (double phi : {0.0, 30.0, 181.0, 359.0}) {
            SphericalDeg s = spherical_angles_deg(direction_deg(theta, phi));
            EXPECT_NEAR(s.theta, theta, 1e-9);
            if (theta > 0) {
                EXPECT_NEAR(s.phi, phi, 1e-9);
            }
        }
}

TEST(Angles, HalfDiffRoundTripOnRandomDirections)
{
    std::mt19937 rng(42);
    for (int k = 0; k < 10000; ++k) {
        Vec3 wi = random_upper_direction(rng), wv = random_upper_direction(rng);
        HalfDiffDeg a = half_diff_from_directions(wi, wv);
        ASSERT_GE(a.theta_h, 0.0);
        ASSERT_LE(a.theta_h, 90.0);
        ASSERT_LE(a.theta_d, 90.0 + 1e-9);
        DirectionPair p = directions_from_half_diff(a);
        EXPECT_LT(angle_between(p.wi, wi), 1e-7) << k;
        EXPECT_LT(angle_between(p.wv, wv), 1e-7) << k;
    }
}

TEST(Angles, DirectionsFromRandomHalfDiffRoundTrip)
{
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int k = 0; k < 10000; ++k) {
        HalfDiffDeg a{80.0 * u(rng) + 1.0, 360.0 * u(rng), 80.0 * u(rng) + 1.0, 360.0 * u(rng)};
        DirectionPair p = directions_from_half_diff(a);
        HalfDiffDeg b = half_diff_from_directions(p.wi, p.wv);
        EXPECT_NEAR(b.theta_h, a.theta_h, 1e-7);
        EXPECT_NEAR(b.theta_d, a.theta_d, 1e-7);
        EXPECT_NEAR(std::remainder(b.phi_h - a.phi_h, 360.0), 0.0, 1e-6);
        EXPECT_NEAR(std::remainder(b.phi_d - a.phi_d, 360.0), 0.0, 1e-6);
    }
}

TEST(Angles, KnownConfigurations)
{
    // Mirror configuration: H on the normal, theta_d is the incidence angle.
    HalfDiffDeg a = half_diff_from_directions(direction_deg(30, 0), direction_deg(30, 180));
    EXPECT_NEAR(a.theta_h, 0.0, 1e-9);
    EXPECT_NEAR(a.theta_d, 30.0, 1e-9);
    // Retro-reflection: wi = wv = H.
    HalfDiffDeg b = half_diff_from_directions(direction_deg(40, 70), direction_deg(40, 70));
    EXPECT_NEAR(b.theta_h, 40.0, 1e-9);
    EXPECT_NEAR(b.phi_h, 70.0, 1e-9);
    EXPECT_NEAR(b.theta_d, 0.0, 1e-6);
    // phi_d = 90: wi and wv are mirror images across the plane of N and H, so
    // they share one elevation, cos(theta_i) = cos(theta_h) cos(theta_d).
    DirectionPair p = directions_from_half_diff({30.0, 0.0, 45.0, 90.0});
    EXPECT_NEAR(p.wi.z, p.wv.z, 1e-12);
    EXPECT_NEAR(p.wi.z, std::cos(30 * kDegToRad) * std::cos(45 * kDegToRad), 1e-12);
}

TEST(Angles, PhiDFoldsIntoQuarter)
{
    EXPECT_DOUBLE_EQ(fold_phi_d_deg(0.0), 0.0);
    EXPECT_DOUBLE_EQ(fold_phi_d_deg(90.0), 90.0);
    EXPECT_NEAR(fold_phi_d_deg(120.0), 60.0, 1e-12);  // bilateral: 180 - phi_d
    EXPECT_NEAR(fold_phi_d_deg(200.0), 20.0, 1e-12);  // reciprocity: phi_d - 180
    EXPECT_NEAR(fold_phi_d_deg(-30.0), 30.0, 1e-12);
    for (double p = -720.0; p <= 720.0; p += 7.5) {
        double f = fold_phi_d_deg(p);
        EXPECT_GE(f, 0.0);
        EXPECT_LE(f, 90.0);
        // Invariant under both symmetries.
        EXPECT_NEAR(fold_phi_d_deg(p + 180.0), f, 1e-9);
        EXPECT_NEAR(fold_phi_d_deg(180.0 - p), f, 1e-9);
    }
}

TEST(Angles, ReciprocityShiftsPhiDByHalfTurn)
{
    std::mt19937 rng(5);
    for (int k = 0; k < 1000; ++k) {
        Vec3 wi = random_upper_direction(rng), wv = random_upper_direction(rng);
        HalfDiffDeg a = half_diff_from_directions(wi, wv), b = half_diff_from_directions(wv, wi);
        if (a.theta_d < 1e-3) continue;
        EXPECT_NEAR(std::remainder(b.phi_d - a.phi_d - 180.0, 360.0), 0.0, 1e-6);
        EXPECT_NEAR(fold_phi_d_deg(a.phi_d), fold_phi_d_deg(b.phi_d), 1e-6);
    }
}

TEST(Angles, ApproximateArcCosineIsWithinItsBound)
{
    // Abramowitz and Stegun 4.4.46 promise 2e-8 rad; checked on a fine grid of
    // [-1, 1], its ends, and just inside them (where the square root decides).
    double worst = 0.0;
    for (int k = 0; k <= 200000; ++k) {
        const double x = -1.0 + k / 100000.0;
        worst = std::max(worst, std::fabs(acos_approx(x) - std::acos(x)));
    }
    for (double x : {-1.0, -1.0 + 1e-15, -1e-300, 0.0, 1e-300, 1.0 - 1e-15, 1.0})
        worst = std::max(worst, std::fabs(acos_approx(x) - std::acos(x)));
    EXPECT_LE(worst, 2.5e-8);
    EXPECT_EQ(clamp_unit(std::nan("")), 1.0);  // as std::fmax(-1, std::fmin(1, NaN))
    EXPECT_EQ(clamp_unit(-3.0), -1.0);
    EXPECT_EQ(clamp_unit(0.25), 0.25);
}

TEST(Angles, ApproximateHalfDiffAnglesMatchTheExactOnes)
{
    // What lookups take: within 2e-6 degrees of the library's arc cosines
    // (a cell of the finest plan is 0.025 degrees), azimuths to rounding.
    std::mt19937 rng(11);
    HalfDiffWanted approximate;
    approximate.approximate = true;
    for (int k = 0; k < 10000; ++k) {
        Vec3 wi = random_upper_direction(rng), wv = random_upper_direction(rng);
        HalfDiffDeg e = half_diff_from_directions(wi, wv), a = half_diff_from_directions(wi, wv, approximate);
        ASSERT_NEAR(a.theta_h, e.theta_h, 2e-6) << k;
        ASSERT_NEAR(a.theta_d, e.theta_d, 2e-6) << k;
        ASSERT_NEAR(a.phi_h, e.phi_h, 1e-9) << k;
        ASSERT_NEAR(std::fmod(a.phi_d - e.phi_d + 540.0, 360.0) - 180.0, 0.0, 1e-9) << k;
    }
}
