// ecoat/reference.h — the reference evaluator: images of a coating computed
// directly from a lookup (no renderer), for thumbnails and comparisons.
#pragma once

#include <string>
#include <vector>

#include "ecoat/lookup.h"
#include "ecoat/result.h"

namespace ecoat {

/// A linear RGB image, rows top to bottom.
struct Image {
    int width = 0, height = 0;
    std::vector<float> rgb;
};

/// A sphere seen by an orthographic camera along -z, lit by a distant light
/// of irradiance 1 from `to_light` (world space): each pixel is the coating's
/// BRDF at its directions times cos(theta_i). The sphere's UVs run along
/// longitude and latitude, `tiles` tiles around; the tangent follows the
/// longitude. Pixels off the sphere are 0.
Image render_sphere(const Evaluator& coating, int size, Vec3 to_light, double tiles = 3.0);

/// Writes an 8-bit sRGB PNG of a linear image: scaled so that its 99th
/// percentile maps to white, then converted with OpenImageIO's colour
/// management (OpenColorIO). Written to a temporary file, read back and
/// compared with what was meant (a full disk fails here), then renamed.
Status write_preview_png(const Image& image, const std::string& path);

}  // namespace ecoat
