// ecoat/analysis.h — measurements made on coatings, as a gonioreflectometer
// would make them (SPEC §6).
#pragma once

#include <vector>

#include "ecoat/coating_model.h"
#include "ecoat/lookup.h"

namespace ecoat {

/// The paper's pixel-lifetime experiment: the camera at 45 degrees, the light
/// sweeping the plane of incidence in `step_deg` steps over [-80, 80] degrees
/// (signed elevation; the mirror direction is +45). Pixels of pitch
/// `pixel_mm` over a patch of `patch_px` x `patch_px`. The pixel of highest
/// contrast is the one whose excess over the patch mean (which removes the
/// spatially uniform clear-coat highlight) peaks highest.
struct LifetimeSweep {
    std::vector<double> light_deg;  ///< signed light elevation of each step
    std::vector<double> curve;      ///< that pixel's luminance excess per step
    double peak_deg = 0.0;          ///< light elevation at the peak
    double lifetime_deg = 0.0;      ///< width of the peak at half its height
    double roughness = 0.0;         ///< total variation within the peak / (2 x peak): 1 for a clean peak
    /// The same measures, medians over the `top` pixels of highest contrast.
    double median_lifetime_deg = 0.0;
    double median_roughness = 0.0;
};
LifetimeSweep lifetime_sweep(const Evaluator& coating, double pixel_mm, int patch_px, double step_deg = 1.0,
                             int top = 16);

/// PU21 (Mantiuk and Azimi 2021, "banding + glare" fit): absolute luminance in
/// cd/m^2, clamped to [0.005, 10000], to perceptually uniform units; 100 cd/m^2
/// encodes to about 256.
double pu21_encode(double luminance_nits);

/// PSNR in dB between two linear RGB images of equal size: on the values,
/// with `peak` as the peak (0: the reference's maximum).
double psnr(const std::vector<float>& image, const std::vector<float>& reference, double peak = 0.0);

/// PU21-PSNR in dB: both images' luminance put on a display whose white,
/// 100 cd/m^2, is the reference's 95th percentile, PU21-encoded, then PSNR
/// with the encoding of 100 cd/m^2 (about 256) as the peak.
double pu21_psnr(const std::vector<float>& image, const std::vector<float>& reference);

}  // namespace ecoat
