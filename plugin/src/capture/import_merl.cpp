// import_merl.cpp — the MERL BRDF database's binary format (Matusik, Pfister,
// Brand and McMillan 2003) to an isotropic dataset (ecoat import merl).
//
// Layout, as the database's own reader (BRDFRead.cpp) has it: three int32
// dims (90 theta_h, 90 theta_d, 180 phi_d), then 90 * 90 * 180 float64 for
// red, the same for green and blue, scaled by 1/1500, 1.15/1500, 1.66/1500.
// Cell (ih, id, ip) holds index ip + 180 (id + 90 ih). theta_h's index is
// square-root mapped, ih = floor(90 sqrt(theta_h / 90 deg)); theta_d's is
// uniform, id = floor(theta_d); phi_d's covers [0, 180) deg in 1 deg cells
// (phi_d and phi_d + 180 are one by reciprocity). Negative values mark cells
// without a measurement.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <vector>

#include "ecoat/atomic_file.h"
#include "ecoat/capture.h"
#include "ecoat/log.h"

namespace ecoat {

namespace {

constexpr int kThetaH = 90, kThetaD = 90, kPhiD = 180;
constexpr size_t kCells = size_t(kThetaH) * kThetaD * kPhiD;
constexpr double kScale[3] = {1.0 / 1500.0, 1.15 / 1500.0, 1.66 / 1500.0};

// Floors with a little slack, so that a sample exactly on a cell's edge (the
// plan's theta_h of 5 deg steps land on whole indices) is not pushed below it
// by rounding.
int floor_index(double x, int count)
{
    return std::clamp(int(std::floor(x + 1e-7)), 0, count - 1);
}

}  // namespace

Result<Dataset> import_merl(const std::string& path, const PlanOptions& plan, int tile_size, double tile_mm)
{
    using R = Result<Dataset>;
    const std::string at = "MERL file '" + path + "'";
    if (plan.representation != Representation::isotropic &&
        plan.representation != Representation::bivariate_isotropic)
        return R::failure(at +
                          ": MERL data are isotropic; the plan must be isotropic or bivariate-isotropic");
    if (std::string why = input_file_problem(path); !why.empty())
        return R::failure("cannot read " + at + ": " + why);
    std::ifstream in(path, std::ios::binary);
    if (!in) return R::failure("cannot read " + at);
    std::int32_t dims[3];
    if (!in.read(reinterpret_cast<char*>(dims), sizeof dims))
        return R::failure(at + ": shorter than its header");
    if (dims[0] != kThetaH || dims[1] != kThetaD || dims[2] != kPhiD)
        return R::failure(at + ": dims " + std::to_string(dims[0]) + " x " + std::to_string(dims[1]) + " x " +
                          std::to_string(dims[2]) + ", expected 90 x 90 x 180");
    std::vector<double> values(3 * kCells);
    if (!in.read(reinterpret_cast<char*>(values.data()), std::streamsize(values.size() * sizeof(double))))
        return R::failure(at + ": shorter than 3 x 90 x 90 x 180 float64 values");
    if (in.peek() != std::char_traits<char>::eof()) return R::failure(at + ": longer than its dims say");
    for (size_t k = 0; k < values.size(); ++k)
        if (!std::isfinite(values[k]))
            return R::failure(at + ": value " + std::to_string(k) + " is not finite");

    DatasetHeader header;
    header.plan = plan;
    header.tile_width = header.tile_height = tile_size;
    header.tile_size_mm = tile_mm;
    header.source = "import merl " + path;
    auto d = make_empty_dataset(header);
    if (!d) return R::failure(d.error());

    auto cell = [](int ih, int id, int ip) {
        return size_t(ip) + size_t(kPhiD) * (size_t(id) + size_t(kThetaD) * ih);
    };
    auto valid = [&](size_t c) {
        return values[c] >= 0.0 && values[c + kCells] >= 0.0 && values[c + 2 * kCells] >= 0.0;
    };
    int filled = 0;
    for (int s = 0; s < d->slot_count(); ++s) {
        const Sample& smp = d->plan.samples[s];
        int ih = floor_index(std::sqrt(std::max(0.0, smp.theta_h) / 90.0) * kThetaH, kThetaH);
        int id = floor_index(smp.theta_d, kThetaD);
        int ip = floor_index(std::fmod(wrap_degrees(smp.phi_d), 180.0), kPhiD);
        size_t c = cell(ih, id, ip);
        if (!valid(c)) {
            // No measurement here: the nearest measured cell, in index steps.
            size_t best = SIZE_MAX;
            long best_d = -1;
            for (int r = 1; r < 90 && best == SIZE_MAX; ++r)
                for (int a = std::max(0, ih - r); a <= std::min(kThetaH - 1, ih + r); ++a)
                    for (int b = std::max(0, id - r); b <= std::min(kThetaD - 1, id + r); ++b)
                        for (int p = ip - r; p <= ip + r; ++p) {
                            size_t q = cell(a, b, (p + kPhiD) % kPhiD);
                            long dist =
                                long(a - ih) * (a - ih) + long(b - id) * (b - id) + long(p - ip) * (p - ip);
                            if (valid(q) && (best_d < 0 || dist < best_d)) best = q, best_d = dist;
                        }
            if (best == SIZE_MAX)
                return R::failure(at + ": no valid (non-negative) value near " + std::to_string(s));
            c = best;
            ++filled;
        }
        const float rgb[3] = {float(values[c] * kScale[0]), float(values[c + kCells] * kScale[1]),
                              float(values[c + 2 * kCells] * kScale[2])};
        for (int y = 0; y < tile_size; ++y)
            for (int x = 0; x < tile_size; ++x) std::memcpy(d->texel(s, x, y), rgb, sizeof rgb);
    }
    if (filled > 0)
        log_warning(at + ": " + std::to_string(filled) + " samples fell on cells without a measurement " +
                    "(negative values) and took the nearest measured cell");
    return d;
}

}  // namespace ecoat
