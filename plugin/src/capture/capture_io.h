// capture_io.h — internal to the capture code: colour conversion through
// OpenColorIO, photographs through OpenImageIO, and the homography that
// rectifies a tile. Neither library's types leave capture_io.cpp.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "ecoat/capture.h"
#include "ecoat/result.h"

namespace ecoat::capture {

/// `s` with ASCII letters in lower case: colour-space names, table columns
/// and file extensions compare case-insensitively through it.
std::string lower(std::string_view s);

/// Colour conversions to and from linear Rec.709 in one OCIO config.
class ColorConverter {
public:
    /// Resolves the config (ColorOptions' order) and checks that it knows
    /// linear Rec.709.
    static Result<ColorConverter> open(const ColorOptions& options);
    /// Where the config came from, for messages ("built-in", a path).
    const std::string& source() const;
    /// The config's name for a space given by name or a common alias
    /// ("sRGB", "linear"/"lin_rec709", "XYZ"); fails with the known names.
    Result<std::string> resolve(std::string_view space) const;
    /// Converts interleaved RGB in place, from `space` to linear Rec.709.
    Status to_linear(std::vector<float>& rgb, std::string_view space) const;
    /// Converts interleaved RGB in place, from linear Rec.709 to `space`.
    Status from_linear(std::vector<float>& rgb, std::string_view space) const;

    ColorConverter(ColorConverter&&) noexcept;
    ColorConverter& operator=(ColorConverter&&) noexcept;
    ~ColorConverter();

private:
    ColorConverter();
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// A photograph as interleaved linear Rec.709 RGB floats.
struct Photo {
    int width = 0, height = 0;
    std::vector<float> rgb;
    float* at(int x, int y) { return rgb.data() + (size_t(y) * width + x) * 3; }
    const float* at(int x, int y) const { return rgb.data() + (size_t(y) * width + x) * 3; }
};

/// Reads any image OIIO reads, converts its first three channels (a grey image
/// is replicated) from `color_space` (empty: the file's own, else sRGB for
/// integer and linear Rec.709 for float data) to linear Rec.709.
Result<Photo> read_photo(const std::string& path, const ColorConverter& color,
                         const std::string& color_space);

/// Writes a photograph: EXR as half-float linear; PNG/JPEG as 8-bit sRGB
/// (encoded through OCIO), to a temporary file first and then renamed.
Status write_photo(const std::string& path, const Photo& photo, SimulateCaptureOptions::Format format,
                   const ColorConverter& color);

struct Point2 {
    double x = 0, y = 0;
};

/// Rectifies the quadrilateral `corners` (image px; tile corners u,v = 0,0;
/// 1,0; 1,1; 0,1) onto a tile_size x tile_size tile by a homography (OIIO's
/// warp), each texel the mean of the photo over its footprint.
Result<std::vector<float>> rectify(const Photo& photo, const std::array<Point2, 4>& corners, int tile_size);

/// The homography mapping 4 points `from` to 4 points `to` (row-major 3x3,
/// column-vector convention, h[8] = 1); false when degenerate.
bool homography(const std::array<Point2, 4>& from, const std::array<Point2, 4>& to, std::array<double, 9>& h);

}  // namespace ecoat::capture
