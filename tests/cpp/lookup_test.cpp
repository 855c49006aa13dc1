#include "ecoat/lookup.h"

#include <Imath/half.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>

#include "test_util.h"

using namespace ecoat;

namespace {

std::shared_ptr<const Dataset> shared(Dataset d)
{
    return std::make_shared<const Dataset>(std::move(d));
}

// Tile position of texel (x, y)'s centre.
double centre(int i, int n)
{
    return (i + 0.5) / n;
}

}  // namespace

class EveryRepresentation : public ::testing::TestWithParam<Representation> {};

INSTANTIATE_TEST_SUITE_P(HalfDifference, EveryRepresentation,
                         ::testing::Values(Representation::isotropic, Representation::bivariate_isotropic,
                                           Representation::anisotropic,
                                           Representation::bivariate_anisotropic),
                         [](const auto& test_info) {
                             std::string name(representation_name(test_info.param));
                             std::replace(name.begin(), name.end(), '-', '_');
                             return name;
                         });

TEST_P(EveryRepresentation, CapturedDirectionsReturnTheStoredSample)
{
    auto d = shared(test::numbered_dataset(GetParam(), 2));
    DatasetEvaluator ev(d);
    const int n = d->header.tile_width;
    int checked = 0;
    for (int s = 0; s < d->slot_count(); ++s) {
        const Sample& smp = d->plan.samples[s];
        // Light and camera both on the normal is one configuration, whatever
        // phi_h the anisotropic plans give it (they capture it 24 times).
        if (smp.theta_i < 1e-9 && smp.theta_v < 1e-9 && s > 0) continue;
        ++checked;
        LookupQuery q{direction_deg(smp.theta_i, smp.phi_i), direction_deg(smp.theta_v, smp.phi_v),
                      centre(1, n), centre(0, n)};
        Rgb c = ev.evaluate(q);
        const float* t = d->texel(s, 1, 0);
        ASSERT_NEAR(c.r, t[0], 1e-4 * (1 + t[0])) << "slot " << s << " theta_h " << smp.theta_h;
        ASSERT_NEAR(c.g, t[1], 1e-4 * (1 + t[1])) << "slot " << s;
        ASSERT_NEAR(c.b, t[2], 1e-4 * (1 + t[2])) << "slot " << s;
    }
    EXPECT_GT(checked, d->slot_count() - 24);
}

TEST_P(EveryRepresentation, EdgesBlendOnlyCapturedCellsAndNeverGoBlack)
{
    // Every captured slot holds 1: a lookup anywhere, beyond the captured range
    // included, must give 1 (a black, uncaptured neighbour would pull it down).
    Dataset base = test::numbered_dataset(GetParam(), 2);
    std::fill(base.texels.begin(), base.texels.end(), 1.0f);
    DatasetEvaluator ev(shared(std::move(base)));
    std::mt19937 rng(9);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    for (int k = 0; k < 5000; ++k) {
        HalfDiffDeg a{90.0 * uni(rng), 360.0 * uni(rng), 90.0 * uni(rng), 360.0 * uni(rng)};
        Rgb c = ev.evaluate_half_diff(a, uni(rng), uni(rng));
        ASSERT_TRUE(std::isfinite(c.r));
        ASSERT_NEAR(c.r, 1.0f, 1e-5) << a.theta_h << " " << a.theta_d;
    }
}

TEST(Lookup, HalfwayAlongPhiDIsTheMean)
{
    auto d = shared(test::numbered_dataset(Representation::isotropic, 2));
    DatasetEvaluator ev(d);
    const auto& g = d->plan.grid;
    int s0 = d->plan.cell_slot[g.cell_index(5, 3, 7, 0)], s1 = d->plan.cell_slot[g.cell_index(5, 3, 8, 0)];
    ASSERT_GE(s0, 0);
    ASSERT_GE(s1, 0);
    // phi_d = 37.5 folds from 142.5 (bilateral) and 217.5 (reciprocity) alike.
    for (double phi_d : {37.5, 142.5, 217.5}) {
        Rgb c = ev.evaluate_half_diff({g.theta_h.value(5), 0.0, g.theta_d.value(3), phi_d}, centre(1, 2),
                                      centre(1, 2));
        EXPECT_NEAR(c.r, 0.5 * (d->texel(s0, 1, 1)[0] + d->texel(s1, 1, 1)[0]), 1e-5) << phi_d;
    }
}

TEST(Lookup, HalfwayAlongPhiHIsTheMeanAndWraps)
{
    auto d = shared(test::numbered_dataset(Representation::anisotropic, 2));
    DatasetEvaluator ev(d);
    const auto& g = d->plan.grid;
    auto slot = [&](int iph) { return d->plan.cell_slot[g.cell_index(6, 1, 0, iph)]; };
    Rgb mid = ev.evaluate_half_diff({g.theta_h.value(6), 22.5, 15.0, 90.0}, centre(0, 2), centre(1, 2));
    EXPECT_NEAR(mid.g, 0.5 * (d->texel(slot(1), 0, 1)[1] + d->texel(slot(2), 0, 1)[1]), 1e-5);
    // Between the last azimuth (345) and the first (0).
    Rgb wrap = ev.evaluate_half_diff({g.theta_h.value(6), 352.5, 15.0, 90.0}, centre(0, 2), centre(1, 2));
    EXPECT_NEAR(wrap.g, 0.5 * (d->texel(slot(23), 0, 1)[1] + d->texel(slot(0), 0, 1)[1]), 1e-5);
}

TEST(Lookup, HalfwayAlongThetaDIsTheMean)
{
    auto d = shared(test::numbered_dataset());
    DatasetEvaluator ev(d);
    const auto& g = d->plan.grid;
    int s0 = d->plan.cell_slot[g.cell_index(4, 1, 0, 0)], s1 = d->plan.cell_slot[g.cell_index(4, 2, 0, 0)];
    ASSERT_GE(s0, 0);
    ASSERT_GE(s1, 0);
    HalfDiffDeg a{g.theta_h.value(4), 0.0, 22.5, 90.0};
    Rgb c = ev.evaluate_half_diff(a, centre(0, 4), centre(3, 4));
    EXPECT_NEAR(c.g, 0.5 * (d->texel(s0, 0, 3)[1] + d->texel(s1, 0, 3)[1]), 1e-5);
}

TEST(Lookup, HalfwayAlongThetaHIsTheMeanInSquareRootIndex)
{
    auto d = shared(test::numbered_dataset());
    DatasetEvaluator ev(d);
    const auto& g = d->plan.grid;
    int s0 = d->plan.cell_slot[g.cell_index(6, 0, 0, 0)], s1 = d->plan.cell_slot[g.cell_index(7, 0, 0, 0)];
    // Halfway in the index u = n sqrt(theta_h / 90), not in degrees.
    double theta_h = 90.0 * std::pow(6.5 / 18.0, 2);
    Rgb c = ev.evaluate_half_diff({theta_h, 0.0, 0.0, 90.0}, centre(2, 4), centre(2, 4));
    EXPECT_NEAR(c.r, 0.5 * (d->texel(s0, 2, 2)[0] + d->texel(s1, 2, 2)[0]), 1e-5);
}

TEST(Lookup, SpatialBilinearWrapsAtTheTileEdge)
{
    auto d = shared(test::numbered_dataset());
    DatasetEvaluator ev(d);
    HalfDiffDeg a{0.0, 0.0, 0.0, 90.0};
    int s = d->plan.cell_slot[0];
    // u = 0: halfway between the last and the first column.
    Rgb c = ev.evaluate_half_diff(a, 0.0, centre(1, 4));
    EXPECT_NEAR(c.b, 0.5 * (d->texel(s, 3, 1)[2] + d->texel(s, 0, 1)[2]), 1e-5);
    Rgb w = ev.evaluate_half_diff(a, 1.0, centre(1, 4) + 3.0);
    EXPECT_NEAR(w.b, c.b, 1e-5);
}

TEST(Lookup, BeyondTheCapturedRangeClampsToTheNearestSample)
{
    auto d = shared(test::numbered_dataset());
    DatasetEvaluator ev(d);
    const auto& g = d->plan.grid;
    // theta_h = 89, theta_d = 89: far outside; the nearest cell (17, 5) is not
    // captured, so its nearest captured cell answers.
    int cell = g.cell_index(17, 5, 0, 0);
    ASSERT_LT(d->plan.cell_slot[cell], 0);
    int nearest = d->plan.nearest_slot[cell];
    Rgb c = ev.evaluate_half_diff({89.0, 0.0, 89.0, 90.0}, centre(1, 4), centre(1, 4));
    EXPECT_FLOAT_EQ(c.r, d->texel(nearest, 1, 1)[0]);
}

TEST(Lookup, BelowTheHorizonIsBlack)
{
    DatasetEvaluator ev(shared(test::numbered_dataset()));
    Rgb c = ev.evaluate({Vec3{0.3, 0, -0.5}, direction_deg(10, 0), 0.5, 0.5});
    EXPECT_EQ(c.r, 0.f);
}

TEST(Lookup, BatchMatchesSingleLookups)
{
    auto ev = open_evaluator("synth:metallic", 2);
    ASSERT_TRUE(ev.ok());
    std::vector<LookupQuery> q;
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    for (int k = 0; k < 5000; ++k)
        q.push_back({direction_deg(80 * uni(rng), 360 * uni(rng)),
                     direction_deg(80 * uni(rng), 360 * uni(rng)), uni(rng), uni(rng)});
    std::vector<Rgb> out(q.size());
    evaluate_batch(**ev, q, out, 4);
    for (size_t k = 0; k < q.size(); k += 97) EXPECT_EQ(out[k].g, (*ev)->evaluate(q[k]).g);
}

TEST(Lookup, OpenEvaluatorReportsBadSpecs)
{
    auto a = open_evaluator("synth:nothing");
    ASSERT_FALSE(a.ok());
    EXPECT_NE(a.error().find("nothing"), std::string::npos);
    auto b = open_evaluator("/no/such/file.exr");
    ASSERT_FALSE(b.ok());
    EXPECT_NE(b.error().find("/no/such/file.exr"), std::string::npos);
}

TEST(Lookup, DatasetFromSynthApproachesTheModelAtCapturedDirections)
{
    auto shared_d = shared(test::synth_dataset("metallic", 5, 16));
    auto m = make_coating_model("metallic", 5);
    DatasetEvaluator ev(shared_d);
    for (int s = 0; s < shared_d->slot_count(); s += 7) {
        const Sample& smp = shared_d->plan.samples[s];
        Vec3 wi = direction_deg(smp.theta_i, smp.phi_i), wv = direction_deg(smp.theta_v, smp.phi_v);
        double u = centre(5, 16), v = centre(9, 16);
        Rgb a = ev.evaluate({wi, wv, u, v}), b = (*m)->brdf(u, v, wi, wv);
        EXPECT_NEAR(a.r, b.r, 1e-4 * (1 + b.r));
    }
}

TEST(Lookup, ARefractedDatasetReturnsItsSamplesAtTheDevicesDirections)
{
    DatasetHeader h;
    h.plan = PlanOptions::paper_defaults(Representation::bivariate_isotropic);
    h.plan.refraction_ior = 1.5;
    h.plan.step_theta_h = 3.0;
    h.plan.step_theta_d = 10.0;
    h.tile_width = h.tile_height = 2;
    Dataset d = make_empty_dataset(h).take();
    for (size_t k = 0; k < d.texels.size(); ++k) d.texels[k] = float(k % 97) * 0.01f + 0.1f;
    auto shared_d = shared(std::move(d));
    DatasetEvaluator ev(shared_d);
    for (int s = 0; s < shared_d->slot_count(); ++s) {
        const Sample& smp = shared_d->plan.samples[s];
        Rgb c = ev.evaluate({direction_deg(smp.theta_i, smp.phi_i), direction_deg(smp.theta_v, smp.phi_v),
                             centre(0, 2), centre(1, 2)});
        EXPECT_NEAR(c.r, shared_d->texel(s, 0, 1)[0], 1e-4) << s;
    }
}
