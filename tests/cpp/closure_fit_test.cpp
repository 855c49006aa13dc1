// The closure fit (closure_fit.h): it recovers closures a coating is made of,
// from the exact model and from a dataset sampled from it.
#include "ecoat/closure_fit.h"

#include <gtest/gtest.h>

#include <cmath>

#include "ecoat/lookup.h"
#include "ecoat/synth.h"
#include "test_util.h"

namespace ecoat {
namespace {

std::shared_ptr<const Evaluator> model(const std::string& spec, const LookupOptions& options = {})
{
    auto e = open_evaluator(spec, 1, options);
    EXPECT_TRUE(e.ok()) << e.error();
    return *e;
}

TEST(ClosureFit, LambertIsADiffuseBsdf)
{
    ClosureFit f = fit_closures(*model("synth:lambert"), fit_directions(), 1.5);
    for (float c : {f.diffuse.r, f.diffuse.g, f.diffuse.b}) EXPECT_NEAR(c, 1.0, 1e-3);
    for (float c : {f.glossy.r, f.glossy.g, f.glossy.b}) EXPECT_NEAR(c, 0.0, 1e-3);
    EXPECT_NEAR(f.coat_weight, 0.0, 1e-3);
    EXPECT_LT(f.residual, 1e-3);
}

// Tolerance: 1% of colour and roughness; the search refines to 1e-4.
TEST(ClosureFit, GgxIsCyclesGlossy)
{
    LookupOptions o;
    o.model_parameters = {{"roughness", "0.5"}, {"color", "0.8,0.6,0.4"}};
    ClosureFit f = fit_closures(*model("synth:ggx", o), fit_directions(), 1.5);
    EXPECT_NEAR(f.glossy_roughness, 0.5, 0.005);
    EXPECT_NEAR(f.glossy.r, 0.8, 0.008);
    EXPECT_NEAR(f.glossy.g, 0.6, 0.006);
    EXPECT_NEAR(f.glossy.b, 0.4, 0.004);
    EXPECT_LT(f.diffuse.r, 0.01);
    EXPECT_LT(f.residual, 0.01);
}

}  // namespace
}  // namespace ecoat

namespace ecoat {
namespace {

// Black but within 10 degrees of the mirror direction (a chrome-like
// highlight): most of what the fit sees is zero.
class HighlightOnly final : public Evaluator {
public:
    Rgb evaluate(const LookupQuery& q) const override
    {
        const HalfDiffDeg a = half_diff_from_directions(q.wi, q.wv);
        const float v = a.theta_h < 10.0 ? float(5.0 * (1.0 - a.theta_h / 10.0)) : 0.0f;
        return {v, v, v};
    }
};

// A coating black off its highlight is fitted with finite closures that stay
// dark there and keep a highlight: off it (theta_h 30 to 60 degrees) under
// 0.1 / sr, and the fit's peak over 10x that (seen: 0.21; the closures
// cannot follow a cone of 10 degrees without overshooting around it, and its
// 5 / sr is left to the emission). Fitted by absolute errors, the highlight's mass went into a
// Diffuse of albedo 4 (1.3 / sr everywhere).
TEST(ClosureFit, ACoatingBlackOffItsHighlightStaysDarkThere)
{
    ClosureFit f = fit_closures(HighlightOnly(), fit_directions(), 1.5);
    for (double v : {double(f.diffuse.r), double(f.glossy.r), f.glossy_roughness, f.coat_weight,
                     f.coat_roughness, f.residual})
        EXPECT_TRUE(std::isfinite(v));
    const DirectionPair peak = directions_from_half_diff({0.0, 0.0, 30.0, 90.0});
    const double top = closure_fit_brdf(f, peak.wi, peak.wv).r;
    for (double theta_h : {30.0, 45.0, 60.0}) {
        const DirectionPair p = directions_from_half_diff({theta_h, 0.0, 20.0, 90.0});
        const double off = closure_fit_brdf(f, p.wi, p.wv).r;
        EXPECT_LT(off, 0.1) << "theta_h " << theta_h;
        EXPECT_GT(top, 10.0 * off) << "theta_h " << theta_h;
    }
}

// A white Lambertian that answers NaN for a tenth of the pairs: those are
// left out, and the fit is still the Lambertian (1e-3) with a finite residual.
class LambertWithHoles final : public Evaluator {
public:
    Rgb evaluate(const LookupQuery& q) const override
    {
        const float v = std::fmod(q.wi.x * 1000.0 + 10.0, 1.0) < 0.1 ? std::nanf("") : float(1.0 / kPi);
        return {v, v, v};
    }
};

TEST(ClosureFit, PairsWithoutAFiniteValueAreLeftOut)
{
    ClosureFit f = fit_closures(LambertWithHoles(), fit_directions(), 1.5);
    for (float c : {f.diffuse.r, f.diffuse.g, f.diffuse.b}) EXPECT_NEAR(c, 1.0, 1e-3);
    EXPECT_TRUE(std::isfinite(f.residual));
    EXPECT_LT(f.residual, 1e-3);
}

}  // namespace
}  // namespace ecoat
