// The per-texel Native fit (native_fit.h) against the data it is fitted to.
#include "ecoat/native_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "ecoat/synth.h"

using namespace ecoat;

namespace {

Dataset synth(const std::string& preset, Representation r, int tile, ModelParameters params = {})
{
    SynthOptions o;
    o.preset = preset;
    o.plan = PlanOptions::paper_defaults(r);
    o.tile_size = tile;
    o.parameters = std::move(params);
    return synthesize_dataset(o).take();
}

double luminance(Rgb c)
{
    return 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b;
}

}  // namespace

// A dataset of Cycles' own Glossy BSDF has no flakes and nothing the view
// table must correct: Native is the closure fit itself (table within 2% of 1,
// every flake black, the error within 2% of the data).
TEST(NativeFit, ClosureDataLeavesNoFlakes)
{
    Dataset d = synth("ggx", Representation::isotropic, 1, {{"roughness", "0.4"}, {"color", "0.9,0.7,0.5"}});
    const NativeFit fit = fit_native(d);
    for (const FlakeTexel& f : fit.flakes) EXPECT_LT(luminance(f.color), 1e-4);
    for (const Rgb& v : fit.view_color) {
        EXPECT_NEAR(v.r, 1.0, 0.02);
        EXPECT_NEAR(v.g, 1.0, 0.02);
        EXPECT_NEAR(v.b, 1.0, 0.02);
    }
    EXPECT_NEAR(fit.base.glossy_roughness, 0.4, 0.01);
    EXPECT_LT(native_fit_error(d, fit).texel, 0.02);
}

// Flakes: the direct per-texel fit must follow the data closer than the base
// alone and than flakes drawn from the data's distributions (the AxF-to-MDL
// way), per texel, while the tile's mean stays as close as the base's. The
// figures are printed for docs/native.md.
class NativeFlakes : public ::testing::TestWithParam<Representation> {};

TEST_P(NativeFlakes, DirectFitBeatsTheStatisticalFlakes)
{
    Dataset d = synth("metallic", GetParam(), 16);
    const NativeFit direct = fit_native(d);
    NativeFit base_only = direct;
    for (FlakeTexel& f : base_only.flakes) f.color = {};
    const NativeFit statistical = statistical_flakes(direct);
    const NativeError e_direct = native_fit_error(d, direct), e_base = native_fit_error(d, base_only),
                      e_stat = native_fit_error(d, statistical);
    std::printf(
        "%s: per texel RMS error direct %.3f, statistical %.3f, base only %.3f; "
        "tile mean direct %.3f, statistical %.3f, base only %.3f\n",
        std::string(representation_name(GetParam())).c_str(), e_direct.texel, e_stat.texel, e_base.texel,
        e_direct.mean, e_stat.mean, e_base.mean);
    EXPECT_LT(e_direct.texel, e_stat.texel);
    EXPECT_LT(e_direct.texel, e_base.texel);
    EXPECT_LT(e_direct.mean, e_base.mean);
}

INSTANTIATE_TEST_SUITE_P(Representations, NativeFlakes,
                         ::testing::Values(Representation::bivariate_isotropic, Representation::isotropic,
                                           Representation::anisotropic, Representation::btf),
                         [](const auto& param_info) {
                             std::string n(representation_name(param_info.param));
                             for (char& c : n)
                                 if (c == '-') c = '_';
                             return n;
                         });

// The lower envelope: 2% of the texels below it, per channel.
TEST(NativeFit, LowerEnvelopeIsTheTwoPercentQuantile)
{
    std::vector<float> tile(100 * 3);
    for (int k = 0; k < 100; ++k)
        for (int c = 0; c < 3; ++c) tile[size_t(k) * 3 + size_t(c)] = float((k * 37) % 100) + float(c);
    const Rgb low = lower_envelope(tile.data(), 100);
    EXPECT_FLOAT_EQ(low.r, 1.f);
    EXPECT_FLOAT_EQ(low.g, 2.f);
    EXPECT_FLOAT_EQ(low.b, 3.f);
}
