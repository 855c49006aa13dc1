#include "ecoat/btf.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>

#include "ecoat/lookup.h"
#include "ecoat/plan.h"
#include "test_util.h"

using namespace ecoat;

TEST(Btf, RingDirectionsAreTheirOwnNeighbours)
{
    const auto& dirs = btf_ring_directions();
    for (int k = 0; k < kBtfDirections; ++k) {
        BtfNeighbours n = btf_neighbours(direction_deg(dirs[k].theta, dirs[k].phi));
        EXPECT_EQ(n.index[0], k);
        EXPECT_NEAR(n.weight[0], 1.0, 1e-9) << k;
    }
}

TEST(Btf, WeightsAreAPartitionOfUnity)
{
    std::mt19937 rng(4);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    for (int k = 0; k < 5000; ++k) {
        BtfNeighbours n = btf_neighbours(direction_deg(89.9 * uni(rng), 360.0 * uni(rng)));
        double sum = 0.0;
        for (double w : n.weight) {
            EXPECT_GE(w, 0.0);
            sum += w;
        }
        EXPECT_NEAR(sum, 1.0, 1e-9);
        EXPECT_NE(n.index[0], n.index[1]);
        EXPECT_NE(n.index[1], n.index[2]);
    }
}

// Each light's specular pair (the camera at its mirror direction: the same
// elevation, the azimuth turned by 180 degrees) shows the same light with the
// ring direction nearest that mirror, by brute force over the others
// (angles within 1e-9, so that either of two equally near ones passes);
// every other pair shows itself.
TEST(Btf, SpecularPairsShowTheClosestOtherPair)
{
    const std::vector<int> map = btf_specular_replacement();
    ASSERT_EQ(map.size(), size_t(kBtfDirections) * kBtfDirections);
    const auto& dirs = btf_ring_directions();
    auto dir = [&](int k) { return direction_deg(dirs[k].theta, dirs[k].phi); };
    for (int i = 0; i < kBtfDirections; ++i) {
        const Vec3 wi = dir(i), mirror{-wi.x, -wi.y, wi.z};
        const int m = btf_mirror(i);
        EXPECT_GT(dot(dir(m), mirror), 1.0 - 1e-12) << "the mirror of direction " << i;
        double nearest = -2.0;
        for (int v = 0; v < kBtfDirections; ++v)
            if (v != m) nearest = std::max(nearest, dot(dir(v), mirror));
        for (int v = 0; v < kBtfDirections; ++v) {
            const int s = i * kBtfDirections + v;
            if (v != m) {
                EXPECT_EQ(map[s], s);
                continue;
            }
            EXPECT_EQ(map[s] / kBtfDirections, i) << "same light";
            const int shown = map[s] % kBtfDirections;
            EXPECT_NE(shown, m);
            EXPECT_NEAR(dot(dir(shown), mirror), nearest, 1e-9) << "light " << i << " shows " << shown;
        }
    }
}

TEST(Btf, CapturedPairsReturnTheStoredSampleWithoutTheFix)
{
    auto d = std::make_shared<const Dataset>(test::numbered_dataset(Representation::btf, 2));
    LookupOptions raw;
    raw.specular_fix = LookupOptions::SpecularFix::off;
    DatasetEvaluator ev(d, raw);
    const auto& dirs = btf_ring_directions();
    for (int s = 0; s < d->slot_count(); s += 13) {
        int i = s / kBtfDirections, v = s % kBtfDirections;
        LookupQuery q{direction_deg(dirs[i].theta, dirs[i].phi), direction_deg(dirs[v].theta, dirs[v].phi),
                      0.25, 0.75};
        EXPECT_NEAR(ev.evaluate(q).g, d->texel(s, 0, 1)[1], 1e-5) << s;
    }
}

TEST(Btf, FitRecoversAKnownLobe)
{
    SpecularLobe truth{5.0, {0.2f, 0.3f, 0.4f}, 180.0, true};
    std::vector<LobeSample> samples;
    for (double ti = 10; ti <= 70; ti += 10)
        for (double off = 0; off <= 12; off += 1.5) {
            Vec3 wi = direction_deg(ti, 0), wv = direction_deg(ti + off, 180);
            samples.push_back({wi, wv, truth.evaluate(wi, wv)});
        }
    SpecularLobe fit = fit_specular_lobe(samples);
    ASSERT_TRUE(fit.enabled);
    EXPECT_NEAR(fit.alpha, truth.alpha, 0.13 * truth.alpha);
    EXPECT_NEAR(fit.k * fit.color.g, truth.k * truth.color.g, 0.1 * truth.k * truth.color.g);
}

TEST(Btf, FixBringsTheHighlightCloserToTheTruth)
{
    auto model = make_coating_model("metallic", 2);
    ASSERT_TRUE(model.ok());
    Dataset d = test::synth_dataset("metallic", 2, 8, Representation::btf);
    d.header.specular = fit_btf_specular(d, model->get());
    ASSERT_TRUE(d.header.specular.enabled);
    auto shared = std::make_shared<const Dataset>(std::move(d));
    LookupOptions raw_options;
    raw_options.specular_fix = LookupOptions::SpecularFix::off;
    DatasetEvaluator fixed(shared), raw(shared, raw_options);
    // The lobe stands for the highlight's shape, the tile mean: compare means
    // (single glints are what no BTF of 81 directions can place).
    double err_fixed = 0, err_raw = 0;
    for (double ti = 12; ti <= 66; ti += 9)
        for (double off = 0; off <= 20; off += 2.5) {
            Vec3 wi = direction_deg(ti, 10), wv = direction_deg(ti + off, 190);
            double t = 0, f = 0, r = 0;
            for (double u = 0.05; u < 1; u += 0.1)
                for (double v = 0.05; v < 1; v += 0.1) {
                    t += (*model)->brdf(u, v, wi, wv).g;
                    f += fixed.evaluate({wi, wv, u, v}).g;
                    r += raw.evaluate({wi, wv, u, v}).g;
                }
            err_fixed += (f - t) * (f - t);
            err_raw += (r - t) * (r - t);
        }
    std::printf("BTF tile-mean squared error near the highlight: fixed %.4g, raw %.4g\n", err_fixed, err_raw);
    EXPECT_LT(err_fixed, 0.5 * err_raw) << err_fixed << " vs " << err_raw;
}
