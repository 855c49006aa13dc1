// ecoat/analysis.h — measurements made on coatings, as a gonioreflectometer
// would make them (docs/cli.md).
#pragma once

#include <vector>

#include "ecoat/coating_model.h"
#include "ecoat/lookup.h"

namespace ecoat {

/// The shape of one pixel's peak over a light sweep.
struct PeakShape {
    double at_deg = 0.0;     ///< light elevation at the maximum
    double width_deg = 0.0;  ///< width at half height (interpolated at both crossings): the lifetime
    /// How far the peak departs from a clean bell: the RMS difference from the
    /// Gaussian of the same height, half-height width and centre (midway
    /// between the crossings) within +-1.5 widths, over the height. 0 for a
    /// Gaussian; shoulders and secondary maxima within the peak (several
    /// flakes in one pixel lighting up at nearby angles) raise it.
    double irregularity = 0.0;
};
/// `curve` sampled at the evenly spaced `x` (degrees); empty input gives zeros.
PeakShape measure_peak(const std::vector<double>& x, const std::vector<double>& curve);

/// The paper's pixel-lifetime experiment: the camera at 45 degrees, the light
/// sweeping the plane of incidence in `step_deg` steps over [-80, 80] degrees
/// (signed elevation; the mirror direction is +45). Pixels of pitch `pixel`
/// (tile units) over a patch of `patch_px` x `patch_px`. A pixel's contrast
/// is its luminance excess over the patch mean (which removes the spatially
/// uniform clear-coat highlight); the `top` pixels whose excess peaks highest
/// are measured.
struct LifetimeSweep {
    std::vector<double> light_deg;  ///< signed light elevation of each step
    std::vector<double> curve;      ///< the highest-contrast pixel's luminance excess per step
    PeakShape peak;                 ///< that pixel's peak
    /// Medians over the `top` pixels of highest contrast.
    double median_lifetime_deg = 0.0;
    double median_irregularity = 0.0;
};
LifetimeSweep lifetime_sweep(const Evaluator& coating, double pixel, int patch_px, double step_deg = 1.0,
                             int top = 16);

}  // namespace ecoat
