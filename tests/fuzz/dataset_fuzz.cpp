// A libFuzzer target for the dataset reader (built by `./run fuzz`, with
// AddressSanitizer and UndefinedBehaviorSanitizer): each input is a dataset
// file held in memory, opened, read and looked up into. Whatever the bytes,
// the reader must answer with a message or with data, and a lookup into data
// it accepted must give finite, non-negative values.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <vector>

#include "ecoat/angles.h"
#include "ecoat/dataset.h"
#include "ecoat/log.h"
#include "ecoat/lookup.h"

namespace {

// Lookups that reach every kind of cell: the pole, the grazing edge, beyond
// the device's elevation, both sides of the phi wrap, tile edges in u and v.
const ecoat::LookupQuery* queries(size_t& count)
{
    using ecoat::direction_deg;
    static const ecoat::LookupQuery q[] = {
        {direction_deg(0, 0), direction_deg(0, 0), 0.0, 0.0},
        {direction_deg(30, 10), direction_deg(20, 200), 0.3, 0.6},
        {direction_deg(89.9, 359.9), direction_deg(89.9, 0.1), 0.999, 0.001},
        {direction_deg(80, 90), direction_deg(5, 270), -3.25, 7.5},
        {direction_deg(45, 0), direction_deg(45, 180), 0.5, 0.5},
    };
    count = sizeof q / sizeof q[0];
    return q;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***)
{
    ecoat::set_log_level(ecoat::LogLevel::quiet);
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    auto reader = ecoat::DatasetReader::open_memory("fuzz.exr", data, size);
    if (!reader) return 0;
    auto dataset = std::make_shared<ecoat::Dataset>(reader->layout());
    const ecoat::DatasetHeader& h = dataset->header;
    // Keep each input cheap: a few million texels at most.
    if (size_t(dataset->slot_count()) * h.tile_width * h.tile_height > (size_t(1) << 22)) return 0;
    if (!reader->read_slots(0, dataset->slot_count(), dataset->texels)) return 0;
    ecoat::DatasetEvaluator evaluator(dataset);
    size_t count = 0;
    const ecoat::LookupQuery* q = queries(count);
    for (size_t k = 0; k < count; ++k) {
        ecoat::Rgb c = evaluator.evaluate(q[k]);
        for (float v : {c.r, c.g, c.b})
            if (!std::isfinite(v) || v < 0.f) {
                std::fprintf(stderr, "lookup %zu gave %g from an accepted dataset\n", k, double(v));
                __builtin_trap();
            }
    }
    return 0;
}
