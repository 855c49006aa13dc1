// ecoat/capture.h — from photographs to a dataset: the capture importer, the
// public measured formats (MERL, UTIA) and a virtual gonioreflectometer that
// takes the photographs a real setup would take (the importer's test).
//
// Angles are in degrees in the frame of angles.h; lengths on the sample in
// millimetres; image positions in pixels, (0, 0) the top-left corner of the
// top-left pixel (pixel centres at +0.5). Photographs are radiance times the
// exposure; the importer divides by the exposure and by a white reference
// (or a calibration factor) to get the BRDF in 1/sr, linear Rec.709.
//
// The capture layout, in units of the tile's edge with the tile centred on
// the origin of the sample plane (x along the tangent, y along the bitangent;
// tile position u = x + 1/2, v = y + 1/2): the coated panel covers
// |x|, |y| <= kPanelHalf (more than the tile, so that the tile's border sees
// coating on both sides); four square fiducial markers of edge kMarkerEdge are
// centred at (±kMarkerCentre, ±kMarkerCentre); the one at (-, -), next to the
// tile corner u = v = 0, is solid black, the other three have a square hole
// of edge kMarkerHole (board-grey) in their centre; a white reference patch (Lambertian,
// albedo 0.99) spans x in [kPatchX0, kPatchX1], |y| <= kPatchHalfHeight.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ecoat/coating_model.h"
#include "ecoat/dataset.h"
#include "ecoat/plan.h"
#include "ecoat/result.h"

namespace ecoat {

inline constexpr double kPanelHalf = 0.56;
inline constexpr double kMarkerCentre = 0.85;
inline constexpr double kMarkerEdge = 0.3;
inline constexpr double kMarkerHole = 0.15;
inline constexpr double kPatchX0 = 1.15, kPatchX1 = 1.55, kPatchHalfHeight = 0.25;

/// Where colour conversions come from: `config` (a path) if given, else $OCIO,
/// else `fallback_config` (the CLI passes Blender's config shipped with bpy),
/// else the small built-in config (linear Rec.709, sRGB, linear CIE XYZ D65,
/// Non-Color). A config this OpenColorIO cannot load is an error when named
/// by `config` or $OCIO, and skipped with a warning when it is the fallback.
struct ColorOptions {
    std::string config;
    std::string fallback_config;
    /// Colour space of the photographs; empty: what each file says, else sRGB
    /// for 8/16-bit integer files and linear Rec.709 for float files.
    std::string color_space;
};

/// Where the tile lies in each photograph.
struct TileGeometry {
    enum class Mode {
        unset,    ///< none chosen: import_images refuses (averaging the whole photo must be asked for)
        whole,    ///< the whole photograph is the tile
        crop,     ///< an axis-aligned rectangle, `crop` = x, y, width, height (px)
        corners,  ///< per row: the table's `corners` column (8 numbers, px)
        markers,  ///< the four fiducial markers of the layout above, found in each photo
    } mode = Mode::unset;
    std::array<double, 4> crop{};
};

struct ImportImagesOptions {
    std::string table;  ///< CSV or JSON (see import_images)
    /// The plan to fill; empty: inferred from the table's angles (the paper's
    /// steps of each representation, and the steps the angles themselves show).
    std::optional<PlanOptions> plan;
    /// Largest angle (degrees) between a photo's light or camera direction and
    /// its plan sample's, for the two to match.
    double tolerance_deg = 0.5;
    bool allow_missing = false;  ///< fill missing samples from the nearest captured
    ColorOptions color;
    TileGeometry geometry;
    int tile_size = 64;           ///< px
    double tile_mm = 5.0;         ///< physical edge of the tile
    std::string white_reference;  ///< table of white-reference photos at the same geometry
    double white_albedo = 0.99;
    double calibration = 0.0;  ///< > 0 and no white reference: BRDF = pixel / exposure * calibration
    int threads = 0;           ///< 0: all cores
};

/// Reads a table of photographs and returns the dataset. The table is CSV
/// (a header row naming the columns) or JSON (an array of objects, or the
/// object `ecoat plan` prints with a `file` added to each sample). Columns:
/// file, theta_i, phi_i, theta_v, phi_v, and optional exposure (seconds, or a
/// relative factor; 1 when absent) and corners ("x0 y0 x1 y1 x2 y2 x3 y3", the
/// tile corners u,v = 0,0; 1,0; 1,1; 0,1 in pixels). Other columns (those of
/// `ecoat plan --format csv`) are ignored. Relative paths are relative to the
/// table. Every failure names the file and the row.
Result<Dataset> import_images(const ImportImagesOptions& options);

/// The photo files a table names (resolved as import_images resolves them),
/// so that an output is never one of them.
Result<std::vector<std::string>> table_files(const std::string& table);

/// The MERL BRDF file (Matusik et al. 2003): int32 dims 90, 90, 180 (theta_h
/// index square-root mapped, theta_d, phi_d over [0, 180)), then R, G, B
/// planes of float64 scaled by 1/1500, 1.15/1500, 1.66/1500. Resampled onto
/// `plan` (isotropic or bivariate isotropic) with one uniform tile of
/// `tile_size` px. Negative (invalid) cells are refused where the plan needs them.
Result<Dataset> import_merl(const std::string& path, const PlanOptions& plan, int tile_size = 1,
                            double tile_mm = 5.0);

/// A UTIA BTF folder: images named tl{theta_i:03}_pl{phi_i:03}_tv{theta_v:03}_pv{phi_v:03}
/// .png (sRGB) or .exr (CIE XYZ, D65), anywhere below `dir` (one folder per
/// view). The angles come from the names; the images must be the 81 x 81 ring
/// directions, already rectified tiles of equal size, BRDF-scaled (no
/// exposure or white reference); `scale` multiplies every value.
struct UtiaOptions {
    ColorOptions color;
    double tolerance_deg = 0.5;
    double tile_mm = 10.0;
    double scale = 1.0;
    int threads = 0;
};
Result<Dataset> import_utia(const std::string& dir, const UtiaOptions& options);

/// The virtual gonioreflectometer.
struct SimulateCaptureOptions {
    std::string preset = "vmp";
    std::uint64_t seed = 1;
    ModelParameters parameters;
    PlanOptions plan;
    int camera_width = 256, camera_height = 192;  ///< px
    enum class Format { png, jpg, exr } format = Format::exr;
    /// Each shot's exposure is its auto-exposure times 2^(-jitter U), U uniform
    /// in [0, 1): up to `exposure_jitter` stops darker, never clipped.
    double exposure_jitter = 0.0;
    /// Gaussian noise, standard deviation as a fraction of full scale, added
    /// before 8-bit quantisation; < 0: 0.002 for png/jpg, 0 for exr.
    double noise = -1.0;
    double camera_distance_mm = 1000.0;  ///< from the tile centre
    double light_distance_mm = 600.0;    ///< the point light, from the tile centre
    int supersampling = 3;               ///< sub-pixels per edge for the layout's edges
    bool white_reference = true;         ///< also photograph a white sample (white.csv)
    ColorOptions color;                  ///< for the sRGB encoding of png/jpg
    int threads = 0;
    /// Replace a non-empty folder that is not an earlier simulated capture.
    bool overwrite = false;
};

/// The marker file of a folder simulate_capture made.
inline constexpr const char* kCaptureMarker = ".ecoat-capture";

/// Writes `dir`/photos/NNNN.ext and `dir`/captures.csv (file, angles,
/// exposure, and the tile's true corners in the photo, which `import images
/// --corners` reads), and with a white reference `dir`/white/NNNN.ext and
/// `dir`/white.csv, one photograph per distinct light/camera pair of the plan
/// (a pair the plan lists twice is photographed once). All of it is built in
/// a temporary folder beside `dir` and moved into place at the end
/// (place_folder): `dir` may be absent, an empty folder (filled), or an
/// earlier capture (its marker file kCaptureMarker; replaced); anything else
/// is refused unless `overwrite`.
Status simulate_capture(const SimulateCaptureOptions& options, const std::string& dir);

}  // namespace ecoat
