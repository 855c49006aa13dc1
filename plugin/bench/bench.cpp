// ecoat_bench: lookup and packing throughput, printed as figures and ratios.
//
//   build/bin/ecoat_bench [--tile 64] [--queries 200000] [--out DIR]
//
// 1. Lookups per second on one core for each representation through the batch
//    API, beside the rate of plainly reading the texels a lookup reads from
//    memory (its images' bilinear steps, each in a random tile): the bound a
//    lookup cannot beat.
// 2. Packing throughput (MB/s of atlas pixels) beside OpenImageIO's maketx
//    making a texture of the same atlas, as a ratio.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "ecoat/dataset.h"
#include "ecoat/log.h"
#include "ecoat/lookup.h"
#include "ecoat/pack.h"

using namespace ecoat;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t0)
{
    return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Images one lookup reads: the corners of the varying axes, or 9 for a BTF
// (3 light by 3 camera directions).
int images_per_lookup(Representation r)
{
    switch (r) {
        case Representation::btf:
            return 9;
        case Representation::isotropic:
        case Representation::anisotropic:
            return 8;
        case Representation::bivariate_isotropic:
        case Representation::bivariate_anisotropic:
            return 4;
    }
    return 4;
}

// Rounds of lookups and bound, alternated; the best of each is kept.
constexpr int kRounds = 3;

}  // namespace

int main(int argc, char** argv)
{
    int tile = 64;
    long queries = 200000;
    fs::path out = "out/bench";
    for (int k = 1; k + 1 < argc; k += 2) {
        std::string a = argv[k];
        if (a == "--tile")
            tile = std::atoi(argv[k + 1]);
        else if (a == "--queries")
            queries = std::atol(argv[k + 1]);
        else if (a == "--out")
            out = argv[k + 1];
        else {
            std::fprintf(stderr, "ecoat_bench: unknown option %s\n", a.c_str());
            return 2;
        }
    }
    set_log_level(LogLevel::warning);
    fs::create_directories(out);
    auto model = make_coating_model("metallic", 1);

    std::printf("bench: lookups, one core, %ld random queries, %dx%d px tiles, synth:metallic, best of %d\n",
                queries, tile, tile, kRounds);
    std::printf("bench: %-22s %8s %14s %14s %7s\n", "representation", "images", "lookups/s", "bound/s",
                "ratio");
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> uni(0.0, 1.0);
    std::vector<LookupQuery> q(queries);
    for (auto& x : q)
        x = {direction_deg(75 * uni(rng), 360 * uni(rng)), direction_deg(75 * uni(rng), 360 * uni(rng)),
             uni(rng), uni(rng)};
    std::vector<Rgb> res(queries);
    Dataset packed_one;
    for (Representation r :
         {Representation::btf, Representation::isotropic, Representation::bivariate_isotropic,
          Representation::anisotropic, Representation::bivariate_anisotropic}) {
        DatasetHeader h;
        h.plan = PlanOptions::paper_defaults(r);
        h.tile_width = h.tile_height = tile;
        auto made = make_empty_dataset(h);
        if (!made) return 1;
        Dataset d = made.take();
        if (Status st = fill_from_model(d, **model); !st) {
            std::fprintf(stderr, "bench: %s\n", st.error().c_str());
            return 1;
        }
        auto shared = std::make_shared<const Dataset>(d);
        DatasetEvaluator ev(shared);

        // The bound: the texels a lookup reads, read plainly. Each of its
        // images is a random tile (a lookup's images are whole tiles apart
        // in memory, as random ones are), read at the query's own bilinear
        // step: two texels on each of two rows, 4 x 3 floats.
        const int images = images_per_lookup(r);
        const int w = tile, rows = tile;
        const size_t tile_floats = size_t(w) * rows * 3;
        std::vector<uint32_t> where(size_t(queries) * images);
        for (auto& s : where) s = uint32_t(rng() % uint32_t(d.slot_count()));
        double sink = 0.0;
        auto read_bound = [&] {
            for (long k = 0; k < queries; ++k) {
                const int x0 = std::min(int(q[k].u * w), w - 2), y0 = std::min(int(q[k].v * rows), rows - 2);
                const size_t row0 = (size_t(y0) * w + x0) * 3, row1 = row0 + size_t(w) * 3;
                for (int j = 0; j < images; ++j) {
                    const float* t = shared->texels.data() + where[size_t(k) * images + j] * tile_floats;
                    for (int c = 0; c < 6; ++c) sink += t[row0 + c] + t[row1 + c];
                }
            }
        };
        // Lookups and bound alternated, the best of each kept: this machine's
        // speed can change between two timings, and a ratio of one fast and
        // one slow timing says nothing of the lookups.
        double lookup_s = 1e30, bound_s = 1e30;
        for (int round = 0; round < kRounds; ++round) {
            auto t0 = Clock::now();
            evaluate_batch(ev, q, res, 1);
            lookup_s = std::min(lookup_s, seconds_since(t0));
            t0 = Clock::now();
            read_bound();
            bound_s = std::min(bound_s, seconds_since(t0));
        }
        const double lookup_rate = double(queries) / lookup_s, bound_rate = double(queries) / bound_s;
        std::printf("bench: %-22s %8d %14.0f %14.0f %7.2f%s\n", std::string(representation_name(r)).c_str(),
                    d.slot_count(), lookup_rate, bound_rate, lookup_rate / bound_rate, sink < 0 ? " " : "");
        if (r == Representation::btf) packed_one = std::move(d);
    }

    // Packing: our pack of the BTF beside maketx on the same atlas.
    const double mb = double(packed_one.texels.size()) * 2.0 / 1e6;  // half-float RGB
    auto t0 = Clock::now();
    if (Status st = pack_dataset(packed_one, (out / "pack").string(), ""); !st) {
        std::fprintf(stderr, "ecoat_bench: %s\n", st.error().c_str());
        return 1;
    }
    double pack_s = seconds_since(t0);
    fs::path atlas_in = out / "atlas-input.exr";
    if (Status st = write_dataset(packed_one, atlas_in.string()); !st) return 1;
    std::string cmd = "maketx --filter box --compression zip -o '" + (out / "maketx.exr").string() + "' '" +
                      atlas_in.string() + "' >/dev/null 2>&1";
    t0 = Clock::now();
    int rc = std::system(cmd.c_str());
    double maketx_s = seconds_since(t0);
    std::printf("bench: packing %d images (%.1f MB of atlas pixels)\n", packed_one.slot_count(), mb);
    std::printf("bench: ecoat pack  %8.2f s  %8.1f MB/s\n", pack_s, mb / pack_s);
    if (rc == 0) {
        std::printf("bench: maketx      %8.2f s  %8.1f MB/s\n", maketx_s, mb / maketx_s);
        std::printf("bench: ratio pack/maketx throughput %.2f\n", maketx_s / pack_s);
    } else {
        std::printf("bench: maketx not available (openimageio-tools): no ratio\n");
    }
    return 0;
}
