// The per-texel Native fit (native_fit.h) against the data it is fitted to.
#include "ecoat/native_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>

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

namespace {

// The panel of tests/python/test_native_vs_measured.py without Cycles: 64 px
// over tiles of 16 texels (a texel a pixel, each pixel a point sample at a
// texel's centre), an orthographic camera straight down on the plane
// [-1, 1]^2, a point light at (0.6, 0.4, 1.6), no world. Measured is the
// lookup (what the OSL shader's closures and emission add up to), Native
// native_brdf; each times the light's irradiance.
struct Panel {
    double psnr = 0.0;      ///< dB, Measured's maximum as the peak
    double contrast = 0.0;  ///< Native's flake contrast over Measured's
    double mean = 0.0;      ///< Native's mean over Measured's
};

// std of luminance less its 9 x 9 box mean (reflected at the edges, as
// numpy's "reflect"), over its mean.
double local_contrast(const std::vector<double>& lum, int n)
{
    auto at = [&](int x, int y) {
        auto reflect = [n](int i) { return i < 0 ? -i : i >= n ? 2 * n - 2 - i : i; };
        return lum[size_t(reflect(y)) * size_t(n) + size_t(reflect(x))];
    };
    double sum = 0.0, sum2 = 0.0, mean = 0.0;
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            double box = 0.0;
            for (int dy = -4; dy <= 4; ++dy)
                for (int dx = -4; dx <= 4; ++dx) box += at(x + dx, y + dy);
            const double d = at(x, y) - box / 81.0;
            sum += d;
            sum2 += d * d;
            mean += at(x, y);
        }
    const double count = double(n) * n;
    const double var = sum2 / count - (sum / count) * (sum / count);
    return std::sqrt(std::max(0.0, var)) / std::max(mean / count, 1e-12);
}

Panel panel(const Dataset& d, const NativeFit& fit)
{
    constexpr int kPixels = 64;
    const int tile = d.header.tile_width;
    const double tiles = double(kPixels) / tile;
    DatasetEvaluator measured(std::shared_ptr<const Dataset>(std::shared_ptr<const Dataset>{}, &d), {});
    const Vec3 light{0.6, 0.4, 1.6}, wv{0.0, 0.0, 1.0};
    std::vector<double> m(size_t(kPixels) * kPixels * 3), n(m.size()), ml(m.size() / 3), nl(ml.size());
    for (int j = 0; j < kPixels; ++j)
        for (int i = 0; i < kPixels; ++i) {
            const Vec3 p{-1.0 + (i + 0.5) * 2.0 / kPixels, -1.0 + (j + 0.5) * 2.0 / kPixels, 0.0};
            const Vec3 to = light - p;
            const double d2 = dot(to, to);
            const Vec3 wi = normalize(to);
            const double e = wi.z / (4.0 * kPi * d2);
            const double u = (i + 0.5) / kPixels * tiles, v = (j + 0.5) / kPixels * tiles;
            const int x = int(std::floor((u - std::floor(u)) * tile)),
                      y = int(std::floor((v - std::floor(v)) * tile));
            const Rgb a = measured.evaluate({wi, wv, u, v}), b = native_brdf(fit, x, y, wi, wv);
            const size_t k = size_t(j) * kPixels + size_t(i);
            const double av[3] = {a.r, a.g, a.b}, bv[3] = {b.r, b.g, b.b};
            for (int c = 0; c < 3; ++c) {
                m[k * 3 + size_t(c)] = e * av[c];
                n[k * 3 + size_t(c)] = e * bv[c];
            }
            ml[k] = e * luminance(a);
            nl[k] = e * luminance(b);
        }
    double peak = 0.0, mse = 0.0, msum = 0.0, nsum = 0.0;
    for (size_t k = 0; k < m.size(); ++k) {
        peak = std::max(peak, m[k]);
        mse += (m[k] - n[k]) * (m[k] - n[k]);
        msum += m[k];
        nsum += n[k];
    }
    mse /= double(m.size());
    return {10.0 * std::log10(peak * peak / mse), local_contrast(nl, kPixels) / local_contrast(ml, kPixels),
            nsum / msum};
}

}  // namespace

// The render test's panel worked out here, for the coatings of docs/native.md's
// table "Native against Measured" (printed; the renders are the test of record:
// this leaves out the dim world and Cycles' sampling, and comes within 0.8 dB).
class NativePanel : public ::testing::TestWithParam<std::pair<const char*, Representation>> {};

TEST_P(NativePanel, PrintsThePanel)
{
    SynthOptions o;
    o.preset = GetParam().first;
    o.plan = PlanOptions::paper_defaults(GetParam().second);
    o.tile_size = 16;
    o.seed = 3;
    const Dataset d = synthesize_dataset(o).take();
    const NativeFit fit = fit_native(d);
    const Panel p = panel(d, fit);
    std::printf("panel %s %s: %.1f dB, contrast kept %.0f%%, mean %.2f\n", GetParam().first,
                std::string(representation_name(GetParam().second)).c_str(), p.psnr, 100.0 * p.contrast,
                p.mean);
    EXPECT_GT(p.psnr, 25.0);  // every coating at least 25 dB (seen: 29.1 to 34.9)
}

INSTANTIATE_TEST_SUITE_P(Coatings, NativePanel,
                         ::testing::Values(std::pair{"metallic", Representation::anisotropic},
                                           std::pair{"utp", Representation::bivariate_isotropic},
                                           std::pair{"metallic", Representation::bivariate_isotropic},
                                           std::pair{"metallic", Representation::btf}),
                         [](const auto& param_info) {
                             std::string n = std::string(param_info.param.first) + "_" +
                                             std::string(representation_name(param_info.param.second));
                             for (char& c : n)
                                 if (c == '-') c = '_';
                             return n;
                         });

// A BTF with the specular fix: Measured shows a specular pair's closest other
// pair and adds the fix's lobe. Native fitted to that (the accumulator given
// the lobe) is closer to Measured on the panel than fitted to the images as
// captured, by at least 1.5 dB (seen: 29.3 against 26.2 dB), its mean within
// 10% of Measured's (seen: 0.96 against 1.10).
TEST(NativeFit, BtfFitsWhatMeasuredShows)
{
    SynthOptions o;
    o.preset = "metallic";
    o.plan = PlanOptions::paper_defaults(Representation::btf);
    o.tile_size = 16;
    o.seed = 3;
    const Dataset d = synthesize_dataset(o).take();
    const SpecularLobe lobe = LookupOptions{}.resolve(d.header);
    ASSERT_TRUE(lobe.enabled);
    const size_t texels = size_t(d.header.tile_width) * size_t(d.header.tile_height);
    NativeAccumulator shown(d.plan, d.header.tile_width, d.header.tile_height, lobe),
        captured(d.plan, d.header.tile_width, d.header.tile_height);
    std::vector<Rgb> lows(size_t(d.slot_count()));
    for (int s = 0; s < d.slot_count(); ++s) {
        lows[size_t(s)] = lower_envelope(d.texel(s, 0, 0), texels);
        shown.add(s, d.texel(s, 0, 0), lows[size_t(s)]);
        captured.add(s, d.texel(s, 0, 0), lows[size_t(s)]);
    }
    const ClosureFit base = fit_base(d, lows, LookupOptions{});
    const NativeFit fit_shown = shown.finish(base, lows), fit_captured = captured.finish(base, lows);
    const Panel a = panel(d, fit_shown), b = panel(d, fit_captured);
    const NativeError ea = native_fit_error(d, fit_shown), eb = native_fit_error(d, fit_captured);
    std::printf(
        "BTF panel: fitted to what Measured shows %.1f dB, mean %.2f (per texel RMS error %.3f, tile mean "
        "%.3f); to the captured images %.1f dB, mean %.2f (%.3f, %.3f)\n",
        a.psnr, a.mean, ea.texel, ea.mean, b.psnr, b.mean, eb.texel, eb.mean);
    EXPECT_GT(a.psnr, b.psnr + 1.5);
    EXPECT_NEAR(a.mean, 1.0, 0.1);
}

namespace {

// The grazing sweep of docs/native.md ("Where Native is off") without Cycles:
// the tile seen straight down under a distant light at theta_i, its mean
// luminance over the texels (each at its centre) and 12 light azimuths,
// Native's native_brdf over Measured's lookup (what the OSL shader adds up to).
double grazing_ratio(const Dataset& d, const NativeFit& fit, double theta_i, double theta_v = 0.0,
                     int azimuths = 12)
{
    DatasetEvaluator measured(std::shared_ptr<const Dataset>(std::shared_ptr<const Dataset>{}, &d), {});
    const int tw = d.header.tile_width, th = d.header.tile_height;
    const Vec3 wv = direction_deg(theta_v, 0.0);
    double m = 0.0, n = 0.0;
    for (int q = 0; q < azimuths; ++q) {
        // 12 azimuths: every 30 degrees; 1: the light 90 degrees across the view
        const Vec3 wi = direction_deg(theta_i, azimuths == 1 ? 90.0 : q * 30.0);
        for (int y = 0; y < th; ++y)
            for (int x = 0; x < tw; ++x) {
                m += luminance(measured.evaluate({wi, wv, (x + 0.5) / tw, (y + 0.5) / th}));
                n += luminance(native_brdf(fit, x, y, wi, wv));
            }
    }
    return n / m;
}

}  // namespace

// Light from grazing angles: utp (bivariate isotropic) under a distant light
// at theta_i from 10 to 82 degrees, seen straight down and at 60 degrees,
// Native's mean luminance over Measured's (printed for docs/native.md, with
// the share the base and coat alone give; tests/python/test_native_vs_measured.py
// renders the first and the last row). Straight down within 0.7 to 1.4 from
// 10 to 75 degrees (seen: 0.79 to 0.91); at 60 degrees with the light 90
// degrees across the view within 0.5 to 2 (seen: 0.69 to 1.68; with GGX
// flakes 10.7 at 75 degrees).
TEST(NativeFit, GrazingLightSweep)
{
    SynthOptions o;
    o.preset = "utp";
    o.plan = PlanOptions::paper_defaults(Representation::bivariate_isotropic);
    o.tile_size = 16;
    o.seed = 3;
    const Dataset d = synthesize_dataset(o).take();
    const NativeFit fit = fit_native(d);
    NativeFit base = fit;
    for (FlakeTexel& f : base.flakes) f.color = {};
    for (const auto& [theta_v, azimuths] : {std::pair{0.0, 12}, {60.0, 12}, {60.0, 1}}) {
        std::string line = "grazing sweep utp, theta_v " + std::to_string(int(theta_v)) +
                           (azimuths == 1 ? ", the light 90 deg across" : ", 12 light azimuths") +
                           ", Native over Measured (base and coat alone):";
        for (double theta : {10.0, 30.0, 50.0, 65.0, 75.0, 82.0}) {
            const double ratio = grazing_ratio(d, fit, theta, theta_v, azimuths);
            char part[64];
            std::snprintf(part, sizeof(part), " %.0f deg %.2f (%.2f)", theta, ratio,
                          grazing_ratio(d, base, theta, theta_v, azimuths));
            line += part;
            if (theta_v == 0.0 && theta <= 75.0) {
                EXPECT_GT(ratio, 0.7) << "straight down, theta_i " << theta;
                EXPECT_LT(ratio, 1.4) << "straight down, theta_i " << theta;
            }
            if (azimuths == 1 && theta <= 75.0) {
                EXPECT_GT(ratio, 0.5) << "at 60 degrees, theta_i " << theta;
                EXPECT_LT(ratio, 2.0) << "at 60 degrees, theta_i " << theta;
            }
        }
        std::printf("%s\n", line.c_str());
    }
}
