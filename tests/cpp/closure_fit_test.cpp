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
