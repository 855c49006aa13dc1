// capture_io.cpp — colour through OpenColorIO, photographs and the tile's
// rectification through OpenImageIO (see capture_io.h).
#include "capture/capture_io.h"

#include <Imath/ImathMatrix.h>
#include <OpenColorIO/OpenColorIO.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "core/atomic_image.h"
#include "core/exr_header.h"
#include "ecoat/atomic_file.h"
#include "ecoat/log.h"

namespace OCIO = OCIO_NAMESPACE;

namespace ecoat::capture {

namespace fs = std::filesystem;

namespace {

// The config used when neither the caller, $OCIO nor Blender's config
// (Blender 5 ships an OCIO 2.4 config, which OCIO 2.1 cannot load) gives one.
// Names follow Blender's config, so that a table written for one works with
// the other. sRGB: the IEC 61966-2-1 curve (gamma 2.4, offset 0.055, linear
// segment); XYZ: CIE 1931 XYZ with the D65 white, to Rec.709 primaries.
constexpr const char* kBuiltinConfig = R"(ocio_profile_version: 2
name: ecoat-builtin
roles:
  reference: Linear Rec.709
  scene_linear: Linear Rec.709
  default_byte: sRGB
  default_float: Linear Rec.709
  data: Non-Color
  default: Linear Rec.709
displays:
  sRGB:
    - !<View> {name: Standard, colorspace: sRGB}
active_displays: []
active_views: []
colorspaces:
  - !<ColorSpace>
    name: Linear Rec.709
    aliases: [lin_rec709, Linear, linear]
    family: linear
    encoding: scene-linear
    isdata: false
  - !<ColorSpace>
    name: sRGB
    aliases: [srgb, sRGB - Texture, srgb_tx]
    family: display
    encoding: sdr-video
    isdata: false
    to_scene_reference: !<ExponentWithLinearTransform> {gamma: 2.4, offset: 0.055}
  - !<ColorSpace>
    name: Linear CIE-XYZ D65
    aliases: [XYZ, xyz, CIE-XYZ-D65, xyz_d65]
    family: linear
    encoding: scene-linear
    isdata: false
    to_scene_reference: !<MatrixTransform> {matrix: [3.2404542, -1.5371385, -0.4985314, 0, -0.9692660, 1.8760108, 0.0415560, 0, 0.0556434, -0.2040259, 1.0572252, 0, 0, 0, 0, 1]}
  - !<ColorSpace>
    name: Non-Color
    aliases: [raw]
    family: data
    isdata: true
)";

// Common names of the three spaces the project speaks of, tried in order
// against whatever config is in use.
const std::vector<std::string>& aliases_of(std::string_view canonical)
{
    static const std::vector<std::string> lin = {
        "Linear Rec.709",          "lin_rec709", "Linear Rec.709 (sRGB)",
        "Utility - Linear - sRGB", "lin_srgb",   "Linear"};
    static const std::vector<std::string> srgb = {"sRGB", "sRGB - Texture", "srgb_tx",
                                                  "Utility - sRGB - Texture", "srgb"};
    static const std::vector<std::string> xyz = {"Linear CIE-XYZ D65", "CIE-XYZ-D65", "Utility - XYZ - D60",
                                                 "XYZ"};
    static const std::vector<std::string> none;
    if (canonical == "lin_rec709") return lin;
    if (canonical == "srgb") return srgb;
    if (canonical == "xyz") return xyz;
    return none;
}

std::string canonical_of(std::string_view name)
{
    std::string l = lower(name);
    // OpenImageIO 3 names a file's colour space by the colour interop IDs
    // ("srgb_rec709_scene", "lin_rec709_scene"), OpenImageIO 2 as the file
    // says ("sRGB", "Linear"): the extension's build links the former.
    if (l == "linear" || l == "lin_rec709" || l == "linear rec.709" || l == "scene_linear" ||
        l == "lin_srgb" || l == "lin_rec709_scene")
        return "lin_rec709";
    if (l == "srgb" || l == "srgb_tx" || l == "srgb - texture" || l == "srgb_rec709_scene") return "srgb";
    if (l == "xyz" || l == "cie-xyz-d65" || l == "linear cie-xyz d65" || l == "xyz_d65" ||
        l == "lin_ciexyzd65_scene")
        return "xyz";
    return "";
}

}  // namespace

std::string lower(std::string_view s)
{
    std::string r(s);
    for (char& c : r) c = char(std::tolower(static_cast<unsigned char>(c)));
    return r;
}

struct ColorConverter::Impl {
    OCIO::ConstConfigRcPtr config;
    std::string source;
    std::string linear;  // the config's name of linear Rec.709
};

ColorConverter::ColorConverter() : impl_(std::make_unique<Impl>()) {}
ColorConverter::ColorConverter(ColorConverter&&) noexcept = default;
ColorConverter& ColorConverter::operator=(ColorConverter&&) noexcept = default;
ColorConverter::~ColorConverter() = default;

const std::string& ColorConverter::source() const
{
    return impl_->source;
}

Result<ColorConverter> ColorConverter::open(const ColorOptions& options)
{
    ColorConverter c;
    auto load_file = [&](const std::string& path) -> Status {
        // A FIFO would block OpenColorIO's read for ever; a folder gives a stream error.
        if (std::string why = input_file_problem(path); !why.empty())
            return Status::failure("OCIO config '" + path + "': " + why);
        try {
            c.impl_->config = OCIO::Config::CreateFromFile(path.c_str());
            c.impl_->source = path;
            return {};
        } catch (const std::exception& e) {
            return Status::failure("OCIO config '" + path + "': " + e.what());
        }
    };
    const char* env = std::getenv("OCIO");
    if (!options.config.empty()) {
        if (Status st = load_file(options.config); !st) return Result<ColorConverter>::failure(st.error());
    } else if (env && *env) {
        if (Status st = load_file(env); !st)
            return Result<ColorConverter>::failure(st.error() + " (from $OCIO)");
    } else if (!options.fallback_config.empty()) {
        if (Status st = load_file(options.fallback_config); !st)
            log_debug(st.error() + "; using the built-in config");
    }
    if (!c.impl_->config) {
        try {
            std::istringstream in(kBuiltinConfig);
            c.impl_->config = OCIO::Config::CreateFromStream(in);
            c.impl_->source = "built-in";
        } catch (const std::exception& e) {
            return Result<ColorConverter>::failure(std::string("built-in OCIO config: ") + e.what());
        }
    }
    for (const auto& name : aliases_of("lin_rec709"))
        if (c.impl_->config->getColorSpace(name.c_str())) {
            c.impl_->linear = c.impl_->config->getColorSpace(name.c_str())->getName();
            break;
        }
    if (c.impl_->linear.empty())
        return Result<ColorConverter>::failure(
            "OCIO config '" + c.impl_->source +
            "' has no linear Rec.709 colour space (tried 'Linear Rec.709', "
            "'lin_rec709', 'Utility - Linear - sRGB')");
    return c;
}

Result<std::string> ColorConverter::resolve(std::string_view space) const
{
    const auto& cfg = impl_->config;
    if (auto cs = cfg->getColorSpace(std::string(space).c_str())) return std::string(cs->getName());
    for (const auto& name : aliases_of(canonical_of(space)))
        if (auto cs = cfg->getColorSpace(name.c_str())) return std::string(cs->getName());
    std::string known;
    for (int k = 0; k < cfg->getNumColorSpaces(); ++k)
        known += std::string(k ? ", " : "") + "'" + cfg->getColorSpaceNameByIndex(k) + "'";
    return Result<std::string>::failure("colour space '" + std::string(space) +
                                        "' is not in the OCIO config (" + impl_->source + "): known are " +
                                        known);
}

namespace {

Status apply(const OCIO::ConstConfigRcPtr& config, const std::string& from, const std::string& to,
             std::vector<float>& rgb)
{
    if (from == to || rgb.empty()) return {};
    try {
        auto cpu = config->getProcessor(from.c_str(), to.c_str())->getDefaultCPUProcessor();
        OCIO::PackedImageDesc desc(rgb.data(), long(rgb.size() / 3), 1, 3);
        cpu->apply(desc);
        return {};
    } catch (const std::exception& e) {
        return Status::failure("colour conversion '" + from + "' -> '" + to + "': " + e.what());
    }
}

}  // namespace

Status ColorConverter::to_linear(std::vector<float>& rgb, std::string_view space) const
{
    auto name = resolve(space);
    if (!name) return Status::failure(name.error());
    return apply(impl_->config, *name, impl_->linear, rgb);
}

Status ColorConverter::from_linear(std::vector<float>& rgb, std::string_view space) const
{
    auto name = resolve(space);
    if (!name) return Status::failure(name.error());
    return apply(impl_->config, impl_->linear, *name, rgb);
}

Result<Photo> read_photo(const std::string& path, const ColorConverter& color, const std::string& color_space)
{
    using R = Result<Photo>;
    std::error_code ec;
    if (std::string why = input_file_problem(path); !why.empty())
        return R::failure("cannot read photo '" + path + "': " + why);
    if (std::string problem = exr_file_problem(path); !problem.empty())
        return R::failure("cannot read photo '" + path + "': " + problem);
    OIIO::ImageBuf buf(path);
    if (!buf.read(0, 0, true, OIIO::TypeDesc::FLOAT))
        return R::failure("cannot read photo '" + path + "': " + buf.geterror());
    const OIIO::ImageSpec& spec = buf.spec();
    if (spec.nchannels < 1 || spec.width < 1 || spec.height < 1)
        return R::failure("cannot read photo '" + path + "': no pixels");
    std::string space = color_space;
    if (space.empty()) {
        std::string said = spec.get_string_attribute("oiio:ColorSpace");
        if (!said.empty() && color.resolve(said))
            space = said;
        else
            // The file's own pixel type: once read as float, OpenImageIO 3's spec says float.
            space = buf.nativespec().format.is_floating_point() ? "lin_rec709" : "srgb";
    }
    Photo p;
    p.width = spec.width;
    p.height = spec.height;
    p.rgb.resize(size_t(p.width) * p.height * 3);
    // A grey image becomes R = G = B; channels beyond the third are dropped.
    int channels[3] = {0, spec.nchannels > 1 ? 1 : 0, spec.nchannels > 2 ? 2 : 0};
    OIIO::ImageBuf rgb = OIIO::ImageBufAlgo::channels(buf, 3, channels);
    if (rgb.has_error() ||
        !rgb.get_pixels(OIIO::ROI(spec.x, spec.x + spec.width, spec.y, spec.y + spec.height, 0, 1, 0, 3),
                        OIIO::TypeDesc::FLOAT, p.rgb.data()))
        return R::failure("cannot read photo '" + path + "': " + rgb.geterror());
    for (float v : p.rgb)
        if (!std::isfinite(v)) return R::failure("photo '" + path + "': holds a non-finite value");
    if (Status st = color.to_linear(p.rgb, space); !st)
        return R::failure("photo '" + path + "': " + st.error());
    return p;
}

Status write_photo(const std::string& path, const Photo& photo, SimulateCaptureOptions::Format format,
                   const ColorConverter& color)
{
    using F = SimulateCaptureOptions::Format;
    OIIO::ImageSpec spec(photo.width, photo.height, 3,
                         format == F::exr ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::UINT8);
    std::vector<float> pixels = photo.rgb;
    if (format == F::exr) {
        spec.attribute("oiio:ColorSpace", "Linear");
        spec.attribute("compression", "zip");
    } else {
        for (float& v : pixels) v = std::clamp(v, 0.f, 1.f);
        if (Status st = color.from_linear(pixels, "srgb"); !st) return st;
        spec.attribute("oiio:ColorSpace", "sRGB");
        if (format == F::jpg) spec.attribute("Compression", "jpeg:95");
    }
    auto file = AtomicFile::open(path);
    if (!file) return Status::failure(file.error());
    AtomicFileProxy proxy(*file);
    auto out = OIIO::ImageOutput::create(path);
    if (!out) return Status::failure("cannot write '" + path + "': no writer for this extension");
    if (!out->set_ioproxy(&proxy) || !out->open(path, spec) ||
        !out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()))
        file->fail(out->geterror());
    if (!out->close()) file->fail(out->geterror());
    return file->commit();
}

bool homography(const std::array<Point2, 4>& from, const std::array<Point2, 4>& to, std::array<double, 9>& h)
{
    // Direct linear transform with h[8] = 1: 8 equations in 8 unknowns,
    // solved by Gaussian elimination with partial pivoting.
    double a[8][9];
    for (int k = 0; k < 4; ++k) {
        double x = from[k].x, y = from[k].y, X = to[k].x, Y = to[k].y;
        double r0[9] = {x, y, 1, 0, 0, 0, -X * x, -X * y, X};
        double r1[9] = {0, 0, 0, x, y, 1, -Y * x, -Y * y, Y};
        std::copy(r0, r0 + 9, a[2 * k]);
        std::copy(r1, r1 + 9, a[2 * k + 1]);
    }
    for (int c = 0; c < 8; ++c) {
        int p = c;
        for (int r = c + 1; r < 8; ++r)
            if (std::fabs(a[r][c]) > std::fabs(a[p][c])) p = r;
        if (std::fabs(a[p][c]) < 1e-12) return false;
        for (int j = 0; j < 9; ++j) std::swap(a[c][j], a[p][j]);
        for (int r = 0; r < 8; ++r) {
            if (r == c) continue;
            double f = a[r][c] / a[c][c];
            for (int j = c; j < 9; ++j) a[r][j] -= f * a[c][j];
        }
    }
    for (int k = 0; k < 8; ++k) h[k] = a[k][8] / a[k][k];
    h[8] = 1.0;
    return true;
}

Result<std::vector<float>> rectify(const Photo& photo, const std::array<Point2, 4>& corners, int tile_size)
{
    using R = Result<std::vector<float>>;
    // Oversample the warp so that it only magnifies (about one photo pixel
    // per warped pixel or more), then average k x k blocks with a box filter:
    // each texel is then the mean of the photo over its footprint.
    double edge = 0.0;
    for (int k = 0; k < 4; ++k)
        edge = std::max(
            edge, std::hypot(corners[(k + 1) % 4].x - corners[k].x, corners[(k + 1) % 4].y - corners[k].y));
    const int k = std::clamp(int(std::ceil(edge / tile_size)), 1, 16);
    const double n = double(tile_size) * k;
    std::array<Point2, 4> rect = {Point2{0, 0}, Point2{n, 0}, Point2{n, n}, Point2{0, n}};
    std::array<double, 9> h{};
    if (!homography(corners, rect, h))
        return R::failure("the tile's corners are degenerate (three in a line)");
    OIIO::ImageSpec spec(photo.width, photo.height, 3, OIIO::TypeDesc::FLOAT);
    OIIO::ImageBuf src(spec, const_cast<float*>(photo.rgb.data()));
    // OIIO's matrices act on row vectors (p' = p M): the transpose of h.
    auto f = [&](int i) { return static_cast<float>(h[i]); };
    const Imath::M33f m{f(0), f(3), f(6), f(1), f(4), f(7), f(2), f(5), f(8)};
    OIIO::ImageBuf warped{OIIO::ImageSpec(int(n), int(n), 3, OIIO::TypeDesc::FLOAT)};
    if (!OIIO::ImageBufAlgo::warp(warped, src, m, "triangle", 0.0f, false, OIIO::ImageBuf::WrapClamp, {}, 1))
        return R::failure("warp: " + warped.geterror());
    OIIO::ImageBuf tile{OIIO::ImageSpec(tile_size, tile_size, 3, OIIO::TypeDesc::FLOAT)};
    if (k > 1) {
#if OIIO_VERSION >= OIIO_MAKE_VERSION(3, 0, 0)  // the extension's build; the positional form is deprecated
        const OIIO::ParamValue box[] = {{"filtername", "box"}, {"filterwidth", 1.0f}};
        const bool resized = OIIO::ImageBufAlgo::resize(tile, warped, box, {}, 1);
#else
        const bool resized = OIIO::ImageBufAlgo::resize(tile, warped, "box", 1.0f, {}, 1);
#endif
        if (!resized) return R::failure("resize: " + tile.geterror());
    } else {
        tile = std::move(warped);
    }
    std::vector<float> out(size_t(tile_size) * tile_size * 3);
    if (!tile.get_pixels(OIIO::ROI(0, tile_size, 0, tile_size, 0, 1, 0, 3), OIIO::TypeDesc::FLOAT,
                         out.data()))
        return R::failure("rectify: " + tile.geterror());
    for (float& v : out) v = std::max(v, 0.f);
    return out;
}

}  // namespace ecoat::capture
