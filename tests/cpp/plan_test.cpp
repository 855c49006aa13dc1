#include "ecoat/plan.h"

#include <gtest/gtest.h>

#include <cmath>

#include "ecoat/angles.h"

using namespace ecoat;

namespace {

SamplingPlan plan_for(Representation r, double h, double d, double pd = 5.0, double ph = 15.0)
{
    PlanOptions o = PlanOptions::paper_defaults(r);
    o.step_theta_h = h;
    o.step_theta_d = d;
    o.step_phi_d = pd;
    o.step_phi_h = ph;
    auto p = make_sampling_plan(o);
    EXPECT_TRUE(p.ok()) << p.error();
    return p.take();
}

}  // namespace

// docs/design.md: every count in the paper.
TEST(Plan, IsotropicCounts)
{
    SamplingPlan p = plan_for(Representation::isotropic, 5, 5, 5);
    EXPECT_EQ(p.grid_count, 18 * 18 * 19);
    EXPECT_EQ(p.grid_count, 6156);
    EXPECT_EQ(p.valid_count, 4951);
    EXPECT_EQ(p.samples.size(), 3485u);
}

TEST(Plan, BivariateIsotropicCounts)
{
    SamplingPlan a = plan_for(Representation::bivariate_isotropic, 5, 5);
    EXPECT_EQ(a.grid_count, 324);
    EXPECT_EQ(a.valid_count, 324);
    EXPECT_EQ(a.samples.size(), 243u);
    SamplingPlan b = plan_for(Representation::bivariate_isotropic, 5, 15);
    EXPECT_EQ(b.grid_count, 108);
    EXPECT_EQ(b.valid_count, 108);
    EXPECT_EQ(b.samples.size(), 83u);
    SamplingPlan c = plan_for(Representation::bivariate_isotropic, 2, 2);
    EXPECT_EQ(c.grid_count, 2025);
    EXPECT_EQ(c.valid_count, 2025);
    EXPECT_EQ(c.samples.size(), 1471u);
}

TEST(Plan, AnisotropicCounts)
{
    SamplingPlan p = plan_for(Representation::anisotropic, 5, 15, 5, 15);
    EXPECT_EQ(p.samples.size(), 83u * 24u);
    EXPECT_EQ(p.samples.size(), 1992u);
}

TEST(Plan, BivariateAnisotropicCounts)
{
    SamplingPlan p = plan_for(Representation::bivariate_anisotropic, 5, 15, 5, 15);
    EXPECT_EQ(p.samples.size(), 360u);
    double max_theta_h = 0.0;
    for (const auto& s : p.samples) {
        max_theta_h = std::max(max_theta_h, s.theta_h);
        EXPECT_NEAR(s.theta_d, 0.0, 1e-6);  // coaxial: light and camera together
        EXPECT_NEAR(s.theta_i, s.theta_h, 1e-6);
    }
    EXPECT_NEAR(max_theta_h, 70.0, 1e-9);

    PlanOptions o = PlanOptions::paper_defaults(Representation::bivariate_anisotropic);
    o.azimuth_separation = 15.0;
    auto sep = make_sampling_plan(o);
    ASSERT_TRUE(sep.ok()) << sep.error();
    for (const auto& s : sep->samples) {
        EXPECT_NEAR(s.theta_i, s.theta_v, 1e-9);
        if (s.theta_h > 1.0) {
            EXPECT_NEAR(std::remainder(s.phi_i - s.phi_v, 360.0), 15.0, 1e-6);
        }
    }
}

// The paper's 81 ring directions (Sect. 2): rings 15 degrees apart from the
// pole to 75 degrees with 1, 6, 12, 18, 20 and 24 azimuths, each ring's
// evenly spaced from 0. (Their count alone is fixed at compile time by
// contract.h.) The plan takes every light/camera pair of them light-major,
// sample i * 81 + v, as the BTF lookups index it.
TEST(Plan, BtfSamplesAreTheRingPairsLightMajor)
{
    const int azimuths[] = {1, 6, 12, 18, 20, 24};
    const auto& dirs = btf_ring_directions();
    size_t k = 0;
    for (int ring = 0; ring < 6; ++ring)
        for (int a = 0; a < azimuths[ring]; ++a, ++k) {
            ASSERT_LT(k, dirs.size());
            EXPECT_DOUBLE_EQ(dirs[k].theta, 15.0 * ring) << k;
            EXPECT_NEAR(dirs[k].phi, 360.0 * a / azimuths[ring], 1e-9) << k;
        }
    EXPECT_EQ(k, dirs.size());
    SamplingPlan p = plan_for(Representation::btf, 5, 15);
    ASSERT_EQ(p.samples.size(), dirs.size() * dirs.size());
    for (size_t s = 0; s < p.samples.size(); ++s) {
        const RingDirection &wi = dirs[s / dirs.size()], &wv = dirs[s % dirs.size()];
        const Sample& smp = p.samples[s];
        ASSERT_NEAR(smp.theta_i, wi.theta, 1e-9) << s;
        ASSERT_NEAR(smp.theta_v, wv.theta, 1e-9) << s;
        if (wi.theta > 0) {
            ASSERT_NEAR(std::remainder(smp.phi_i - wi.phi, 360.0), 0.0, 1e-9) << s;
        }
        if (wv.theta > 0) {
            ASSERT_NEAR(std::remainder(smp.phi_v - wv.phi, 360.0), 0.0, 1e-9) << s;
        }
    }
}

TEST(Plan, SquareRootThetaH)
{
    SamplingPlan p = plan_for(Representation::bivariate_isotropic, 5, 15);
    const Axis& a = p.grid.theta_h;
    ASSERT_EQ(a.count, 18);
    const double expected[] = {0.0, 0.2778, 1.1111, 2.5, 4.4444};
    for (int k = 0; k < 5; ++k) EXPECT_NEAR(a.value(k), expected[k], 1e-4);
    EXPECT_NEAR(a.value(17), 80.2778, 1e-4);
    for (int k = 0; k < a.count; ++k) EXPECT_NEAR(a.continuous_index(a.value(k)), k, 1e-9);
}

TEST(Plan, SamplesAreCaptureRecipes)
{
    for (Representation r :
         {Representation::isotropic, Representation::bivariate_isotropic, Representation::anisotropic,
          Representation::bivariate_anisotropic, Representation::btf}) {
        SamplingPlan p = plan_for(r, 5, r == Representation::isotropic ? 5 : 15);
        for (const auto& s : p.samples) {
            EXPECT_LE(s.theta_i, 75.0 + 1e-6);
            EXPECT_LE(s.theta_v, 75.0 + 1e-6);
            // The light/camera directions reproduce the sample's half-difference angles.
            HalfDiffDeg a = half_diff_from_directions(direction_deg(s.theta_i, s.phi_i),
                                                      direction_deg(s.theta_v, s.phi_v));
            EXPECT_NEAR(a.theta_h, s.theta_h, 1e-6);
            EXPECT_NEAR(a.theta_d, s.theta_d, 1e-6);
        }
        if (r == Representation::bivariate_isotropic) {
            for (const auto& s : p.samples) EXPECT_DOUBLE_EQ(s.phi_d, 90.0);
        }
    }
}

TEST(Plan, CellTablesAreConsistent)
{
    SamplingPlan p = plan_for(Representation::isotropic, 5, 5, 5);
    ASSERT_EQ(static_cast<int>(p.cell_slot.size()), p.grid.cell_count());
    int captured = 0;
    for (int c = 0; c < p.grid.cell_count(); ++c) {
        EXPECT_GE(p.nearest_slot[c], 0);
        if (p.cell_slot[c] >= 0) {
            ++captured;
            EXPECT_EQ(p.nearest_slot[c], p.cell_slot[c]);
        }
    }
    // theta_d = 0 cells share one image across phi_d.
    EXPECT_GT(captured, static_cast<int>(p.samples.size()));
    int s0 = p.cell_slot[p.grid.cell_index(3, 0, 0, 0)];
    for (int ipd = 0; ipd < p.grid.phi_d.count; ++ipd)
        EXPECT_EQ(p.cell_slot[p.grid.cell_index(3, 0, ipd, 0)], s0);
}

TEST(Plan, StepsThatDoNotDivideNinetyCoverTheRange)
{
    // The paper's study: theta_h steps of 2..10 degrees, theta_d of 2, 8, 14.
    SamplingPlan a = plan_for(Representation::bivariate_isotropic, 4, 8);
    EXPECT_EQ(a.grid.theta_h.count, 23);  // 90 / 4 = 22.5, rounded up
    EXPECT_EQ(a.grid.theta_d.count, 12);  // 0, 8, ..., 88
    SamplingPlan b = plan_for(Representation::bivariate_isotropic, 10, 14);
    EXPECT_EQ(b.grid.theta_h.count, 9);
    EXPECT_EQ(b.grid.theta_d.count, 7);  // 0, 14, ..., 84
    EXPECT_NEAR(b.grid.theta_d.value(6), 84.0, 1e-12);
    // phi_h closes the circle: its step must divide 360.
    PlanOptions o = PlanOptions::paper_defaults(Representation::anisotropic);
    o.step_phi_h = 25.0;
    auto c = make_sampling_plan(o);
    ASSERT_FALSE(c.ok());
    EXPECT_NE(c.error().find("step_phi_h"), std::string::npos) << c.error();
}

TEST(Plan, TheFixedPhiDCanBeChosen)
{
    PlanOptions o = PlanOptions::paper_defaults(Representation::bivariate_isotropic);
    o.phi_d = 30.0;
    auto p = make_sampling_plan(o);
    ASSERT_TRUE(p.ok()) << p.error();
    for (const auto& s : p->samples) {
        if (s.theta_d > 0) {
            EXPECT_DOUBLE_EQ(s.phi_d, 30.0);
        }
        HalfDiffDeg a =
            half_diff_from_directions(direction_deg(s.theta_i, s.phi_i), direction_deg(s.theta_v, s.phi_v));
        EXPECT_NEAR(a.theta_h, s.theta_h, 1e-6);
    }
    o.phi_d = 120.0;
    EXPECT_FALSE(make_sampling_plan(o).ok());
}

TEST(Plan, BadOptionsAreRefusedWithTheirName)
{
    PlanOptions o = PlanOptions::paper_defaults(Representation::bivariate_isotropic);
    o.step_theta_h = 0.0;
    auto p = make_sampling_plan(o);
    ASSERT_FALSE(p.ok());
    EXPECT_NE(p.error().find("step_theta_h"), std::string::npos) << p.error();
    o = PlanOptions::paper_defaults(Representation::bivariate_isotropic);
    o.step_theta_d = -1.0;
    EXPECT_FALSE(make_sampling_plan(o).ok());
    o = PlanOptions::paper_defaults(Representation::bivariate_isotropic);
    o.max_elevation = 95.0;
    auto q = make_sampling_plan(o);
    ASSERT_FALSE(q.ok());
    EXPECT_NE(q.error().find("max_elevation"), std::string::npos);
    auto r = parse_representation("spherical");
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().find("bivariate-isotropic"), std::string::npos);
    EXPECT_TRUE(parse_representation("bivariate_anisotropic").ok());
}

TEST(Plan, ARefractedGridLiesInsideTheCoat)
{
    PlanOptions o = PlanOptions::paper_defaults(Representation::bivariate_isotropic);
    o.refraction_ior = 1.5;
    o.step_theta_h = 3.0;
    o.step_theta_d = 10.0;
    auto p = make_sampling_plan(o);
    ASSERT_TRUE(p.ok()) << p.error();
    EXPECT_EQ(p->samples.size(), 83u);  // the paper's budget, spent inside the coat
    for (const auto& s : p->samples) {
        EXPECT_LE(s.theta_i, 75.0 + 1e-9);
        // The device's directions, refracted into the coat, give the grid's angles.
        HalfDiffDeg a = half_diff_from_directions(refract_into(direction_deg(s.theta_i, s.phi_i), 1.5),
                                                  refract_into(direction_deg(s.theta_v, s.phi_v), 1.5));
        EXPECT_NEAR(a.theta_h, s.theta_h, 1e-6);
        EXPECT_NEAR(a.theta_d, s.theta_d, 1e-6);
    }
    o.representation = Representation::btf;
    EXPECT_FALSE(make_sampling_plan(o).ok());
}

TEST(Plan, TinyStepsAreRefusedBeforeAnythingIsBuilt)
{
    // 90 / 1e-9 samples overflows an int: refused with the field's name.
    for (double step : {1e-9, 1e-3, -5.0, std::numeric_limits<double>::quiet_NaN()}) {
        PlanOptions o = PlanOptions::paper_defaults(Representation::isotropic);
        o.step_theta_h = step;
        auto p = make_sampling_plan(o);
        ASSERT_FALSE(p.ok()) << step;
        EXPECT_EQ(p.error().rfind("step_theta_h: ", 0), 0u) << p.error();
    }
    // Each axis within bounds, their product not: 0.1 degrees everywhere.
    PlanOptions o = PlanOptions::paper_defaults(Representation::isotropic);
    o.step_theta_h = o.step_theta_d = o.step_phi_d = 0.1;
    auto p = make_sampling_plan(o);
    ASSERT_FALSE(p.ok());
    EXPECT_NE(p.error().find("cells exceeds"), std::string::npos) << p.error();
}

// The nearest captured cell by brute force: squared index distance, phi_h
// wrapping, ties to the lower slot (what the axis-by-axis fill must match).
std::vector<int> nearest_by_brute_force(const SamplingPlan& plan)
{
    const AngularGrid& g = plan.grid;
    auto decode = [&](int c, int out[4]) {
        out[3] = c % g.phi_h.count;
        c /= g.phi_h.count;
        out[2] = c % g.phi_d.count;
        c /= g.phi_d.count;
        out[1] = c % g.theta_d.count;
        out[0] = c / g.theta_d.count;
    };
    std::vector<int> out(g.cell_count(), -1);
    for (int c = 0; c < g.cell_count(); ++c) {
        int a[4];
        decode(c, a);
        long long best = -1;
        for (int k = 0; k < g.cell_count(); ++k) {
            if (plan.cell_slot[k] < 0) continue;
            int b[4];
            decode(k, b);
            long long d2 = 0;
            for (int i = 0; i < 3; ++i) d2 += (long long)(a[i] - b[i]) * (a[i] - b[i]);
            int dp = std::abs(a[3] - b[3]);
            if (g.phi_h.kind == AxisKind::periodic) dp = std::min(dp, g.phi_h.count - dp);
            d2 += (long long)dp * dp;
            if (best < 0 || d2 < best || (d2 == best && plan.cell_slot[k] < out[c])) {
                best = d2;
                out[c] = plan.cell_slot[k];
            }
        }
    }
    return out;
}

TEST(Plan, NearestSlotsMatchABruteForceSearch)
{
    // Exact equality: both are integer distances with the same tie rule.
    std::vector<PlanOptions> cases;
    for (auto r : {Representation::isotropic, Representation::bivariate_isotropic,
                   Representation::anisotropic, Representation::bivariate_anisotropic})
        cases.push_back(PlanOptions::paper_defaults(r));
    PlanOptions low = PlanOptions::paper_defaults(Representation::anisotropic);
    low.max_elevation = 20.0;  // few captured cells: long gaps, phi_h wrapping
    low.step_phi_h = 45.0;
    cases.push_back(low);
    PlanOptions coat = PlanOptions::paper_defaults(Representation::isotropic);
    coat.refraction_ior = 1.5;
    coat.step_theta_d = 10.0;
    cases.push_back(coat);
    for (const PlanOptions& o : cases) {
        auto p = make_sampling_plan(o);
        ASSERT_TRUE(p.ok()) << p.error();
        EXPECT_EQ(p->nearest_slot, nearest_by_brute_force(*p)) << representation_name(o.representation);
    }
}

TEST(Plan, AOneDegreeIsotropicGridIsBuilt)
{
    // 90 x 90 x 91 cells: the fill used to be quadratic in them (minutes).
    PlanOptions o = PlanOptions::paper_defaults(Representation::isotropic);
    o.step_theta_h = o.step_theta_d = o.step_phi_d = 1.0;
    auto p = make_sampling_plan(o);
    ASSERT_TRUE(p.ok()) << p.error();
    EXPECT_EQ(p->grid_count, 90 * 90 * 91);
    for (int s : p->nearest_slot) ASSERT_GE(s, 0);
}

TEST(Plan, MessagesCanNameTheCommandLineOption)
{
    PlanOptions o = PlanOptions::paper_defaults(Representation::bivariate_isotropic);
    o.step_theta_h = -5.0;
    auto p = make_sampling_plan(o);
    ASSERT_FALSE(p.ok());
    EXPECT_EQ(plan_error_as_option(p.error()),
              "option --step-theta-h: step -5 must be a positive number of "
              "degrees up to 90");
    EXPECT_EQ(plan_error_as_option("step_theta_h, step_phi_d: too many"),
              "options --step-theta-h, --step-phi-d: too many");
    EXPECT_EQ(plan_error_as_option("unknown: left alone"), "unknown: left alone");
}
