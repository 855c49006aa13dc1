#include "ecoat/world.h"

#include <OpenImageIO/color.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <numeric>

#include "core/exr_header.h"
#include "core/shading.h"
#include "core/texture_file.h"
#include "ecoat/atomic_file.h"
#include "ecoat/contract.h"

namespace ecoat {

namespace fs = std::filesystem;

namespace {

// Blender's Euler XYZ, R = Rz(z) Ry(y) Rx(x): the Mapping node reads the
// image at R d for world direction d (as the shader's ecoat_world_map turns
// d before it reads the map); the inverse applies -z, -y, -x.
Vec3 inverse_euler_xyz(Vec3 d, Vec3 e)
{
    return rotate_x(rotate_y(rotate_z(d, -e.z), -e.y), -e.x);
}

// The radiance grid: rows from the zenith down, columns in Cycles' u.
struct Grid {
    int width = 0, height = 0;
    std::vector<float> rgb;
};

Result<Grid> load_grid(const WorldOptions& o)
{
    using R = Result<Grid>;
    Grid g;
    g.height = std::max(4, o.resolution);
    g.width = 2 * g.height;
    if (o.color) {
        g.rgb.assign(size_t(g.width) * g.height * 3, 0.f);
        for (size_t k = 0; k < g.rgb.size(); k += 3) {
            g.rgb[k] = o.color->r;
            g.rgb[k + 1] = o.color->g;
            g.rgb[k + 2] = o.color->b;
        }
    } else {
        const std::string what = "world image '" + o.image + "'";
        std::error_code ec;
        if (std::string why = input_file_problem(o.image); !why.empty()) return R::failure(what + ": " + why);
        if (std::string problem = exr_file_problem(o.image); !problem.empty())
            return R::failure(what + ": " + problem);
        OIIO::ImageBuf src(o.image);
        if (!src.read(0, 0, true, OIIO::TypeDesc::FLOAT))
            return R::failure(what + ": not a readable image: " + src.geterror());
        const OIIO::ImageSpec& spec = src.spec();
        if (spec.width < 2 || spec.height < 1) return R::failure(what + ": too small to be an environment");
        OIIO::ImageBuf rgb;
        if (spec.nchannels >= 3) {
            rgb = OIIO::ImageBufAlgo::channels(src, 3, {});
        } else {
            const int grey[3] = {0, 0, 0};
            rgb = OIIO::ImageBufAlgo::channels(src, 3, grey);
        }
        if (!o.colorspace.empty()) {
            if (!o.ocio_config.empty())  // a FIFO would block OpenColorIO's read for ever
                if (std::string why = input_file_problem(o.ocio_config); !why.empty())
                    return R::failure("OCIO config '" + o.ocio_config + "': " + why);
            // Blender's own config where this OpenColorIO reads it (2.1 reads
            // no config newer than 2.1); else OpenImageIO's built-in spaces,
            // which know sRGB, Rec709 and linear by those names.
            auto config = std::make_unique<OIIO::ColorConfig>(o.ocio_config);
            std::string to = "scene_linear";
            if (o.ocio_config.empty() || config->has_error()) {
                config = std::make_unique<OIIO::ColorConfig>("");
                to = "linear";
            }
            const auto names = config->getColorSpaceNames();
            if (std::find(names.begin(), names.end(), o.colorspace) == names.end())
                return R::failure(what + ": colour space '" + o.colorspace +
                                  "' cannot be converted to linear here (OpenColorIO knows " +
                                  std::to_string(names.size()) + " spaces, not this one)");
            OIIO::ImageBuf linear;
            if (!OIIO::ImageBufAlgo::colorconvert(linear, rgb, o.colorspace, to, false, "", "", config.get()))
                return R::failure(what + ": cannot convert from '" + o.colorspace +
                                  "' to linear: " + linear.geterror());
            rgb = std::move(linear);
        }
        // A box filter: each grid texel is the mean of the pixels it covers;
        // never finer than the image (upsampling would blur its edges).
        g.height = std::min(g.height, std::max(4, spec.height));
        g.width = 2 * g.height;
        g.rgb.assign(size_t(g.width) * g.height * 3, 0.f);
        const OIIO::ROI grid_roi(0, g.width, 0, g.height, 0, 1, 0, 3);
#if OIIO_VERSION >= OIIO_MAKE_VERSION(3, 0, 0)  // the keyword form; the positional one is deprecated there
        const OIIO::ParamValue box[] = {{"filtername", "box"}};
        OIIO::ImageBuf small = OIIO::ImageBufAlgo::resize(rgb, box, grid_roi);
#else
        OIIO::ImageBuf small = OIIO::ImageBufAlgo::resize(rgb, "box", 0.0f, grid_roi);
#endif
        if (small.has_error() || !small.initialized())
            return R::failure(what + ": cannot be resampled: " + small.geterror());
        small.get_pixels(OIIO::ROI(0, g.width, 0, g.height, 0, 1, 0, 3), OIIO::TypeDesc::FLOAT, g.rgb.data());
        // Checked after the filter too: resampling never makes a NaN, but an
        // image of huge values can overflow.
        for (float v : g.rgb)
            if (!std::isfinite(v) || v < 0.f)
                return R::failure(what + ": holds NaN, infinite or negative pixels");
    }
    for (float& v : g.rgb) v = float(v * o.strength);
    return g;
}

double luminance(const float* c)
{
    return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
}

// The table's distribution on the grid: each texel's probability (luminance
// times solid angle, mixed with uniform), its solid angle, and the cumulative
// sum in texel order.
struct Distribution {
    std::vector<double> p, omega, cdf;
    // The pdf (1/sr) of directions within texel k of row y.
    double pdf(size_t k, int y) const { return p[k] / cdf.back() / omega[size_t(y)]; }
};

Distribution distribution(const Grid& g)
{
    Distribution d;
    const double dphi = 2.0 * kPi / g.width;
    d.omega.resize(size_t(g.height));
    d.p.resize(size_t(g.width) * g.height);
    double lum_total = 0.0;
    for (int y = 0; y < g.height; ++y) {
        d.omega[size_t(y)] = dphi * (std::cos(kPi * y / g.height) - std::cos(kPi * (y + 1) / g.height));
        for (int x = 0; x < g.width; ++x) {
            const size_t k = size_t(y) * g.width + x;
            d.p[k] = luminance(&g.rgb[k * 3]) * d.omega[size_t(y)];
            lum_total += d.p[k];
        }
    }
    for (int y = 0; y < g.height; ++y)
        for (int x = 0; x < g.width; ++x) {
            const size_t k = size_t(y) * g.width + x;
            const double uniform = d.omega[size_t(y)] / (4.0 * kPi);
            d.p[k] = lum_total > 0.0 ? 0.9 * d.p[k] / lum_total + 0.1 * uniform : uniform;
        }
    d.cdf.resize(d.p.size());
    std::partial_sum(d.p.begin(), d.p.end(), d.cdf.begin());
    return d;
}

std::vector<WorldSample> table(const WorldOptions& o, const Grid& g, const Distribution& dist)
{
    const double total = dist.cdf.back();
    const int n = kWorldTableSide * kWorldTableSide;
    std::vector<WorldSample> out(static_cast<size_t>(n));
    for (int i = 0; i < n; ++i) {
        auto jitter = [&](std::uint64_t salt) {
            return double(shading::mix64(o.seed * 0x9E3779B97F4A7C15ull + std::uint64_t(i) * 4 + salt) >>
                          11) /
                   9007199254740992.0;
        };
        const double u = (i + jitter(0)) / n * total;
        const size_t k = size_t(std::lower_bound(dist.cdf.begin(), dist.cdf.end(), u) - dist.cdf.begin());
        const size_t kk = std::min(k, dist.p.size() - 1);
        const int y = int(kk / size_t(g.width)), x = int(kk % size_t(g.width));
        // Uniform in solid angle within the texel.
        const double c0 = std::cos(kPi * y / g.height), c1 = std::cos(kPi * (y + 1) / g.height);
        const double cos_t = c0 + jitter(1) * (c1 - c0);
        const double sin_t = std::sqrt(std::max(0.0, 1.0 - cos_t * cos_t));
        const double u_img = (x + jitter(2)) / g.width;
        const double phi = (0.5 - u_img) * 2.0 * kPi;
        const Vec3 image_dir{sin_t * std::cos(phi), sin_t * std::sin(phi), cos_t};
        const double pdf = dist.pdf(kk, y);
        const float* L = &g.rgb[kk * 3];
        out[size_t(i)].direction = inverse_euler_xyz(image_dir, o.rotation);
        out[size_t(i)].weight = {float(L[0] / pdf), float(L[1] / pdf), float(L[2] / pdf)};
    }
    return out;
}

// The map: the grid itself, in the image's own directions, and each texel's
// pdf. The shader turns a world direction d into the image's (R d) before it
// reads the map, so each direction finds exactly the grid texel the table
// drew it from (a map resampled into world space would not: a rotated grid's
// nearest texels drop or double a one-texel sun).
WorldMap map(const Grid& g, const Distribution& dist)
{
    WorldMap m;
    m.width = g.width;
    m.height = g.height;
    m.rgba.resize(size_t(m.width) * m.height * 4);
    for (int y = 0; y < m.height; ++y)
        for (int x = 0; x < m.width; ++x) {
            const size_t k = size_t(y) * g.width + x;
            float* out = &m.rgba[k * 4];
            for (int c = 0; c < 3; ++c) out[c] = g.rgb[k * 3 + size_t(c)];
            out[3] = float(dist.pdf(k, y));
        }
    return m;
}

}  // namespace

Result<WorldLight> world_light(const WorldOptions& o)
{
    using R = Result<WorldLight>;
    if (!(o.strength >= 0.0) || !std::isfinite(o.strength))
        return R::failure("the world's strength must be a finite number >= 0");
    if (o.resolution < 4 || o.resolution > 4096)
        return R::failure("the world's resolution must be 4 .. 4096 rows");
    auto grid = load_grid(o);
    if (!grid) return R::failure(grid.error());
    const Distribution dist = distribution(*grid);
    WorldLight light{table(o, *grid, dist), map(*grid, dist)};
    // A radiance x strength so large that a weight overflows (--color 1e38,
    // an image of 1e38s) would hand the shader an infinite light.
    for (const WorldSample& s : light.samples)
        if (!std::isfinite(s.weight.r) || !std::isfinite(s.weight.g) || !std::isfinite(s.weight.b))
            return R::failure(
                "the world's radiance times its strength is too large: a light weight is not finite");
    for (float v : light.map.rgba)
        if (!std::isfinite(v))
            return R::failure(
                "the world's radiance times its strength is too large: a map texel is not finite");
    return light;
}

Result<std::vector<WorldSample>> world_samples(const WorldOptions& o)
{
    using R = Result<std::vector<WorldSample>>;
    auto light = world_light(o);
    if (!light) return R::failure(light.error());
    return std::move(light->samples);
}

Status write_world_table(const std::vector<WorldSample>& samples, const std::string& path)
{
    const int side = kWorldTableSide;
    if (samples.size() != size_t(side) * side)
        return Status::failure("a world table holds exactly SIDE^2 samples");
    OIIO::ImageSpec spec(side, 2 * side, 3, OIIO::TypeDesc::FLOAT);
    spec.attribute("ecoat:world_table", 1);
    OIIO::ImageBuf table(spec, OIIO::InitializePixels::Yes);
    for (int i = 0; i < side * side; ++i) {
        const WorldSample& s = samples[size_t(i)];
        const float d[3] = {float(s.direction.x), float(s.direction.y), float(s.direction.z)};
        const float w[3] = {s.weight.r, s.weight.g, s.weight.b};
        table.setpixel(i % side, i / side, d, 3);
        table.setpixel(i % side, side + i / side, w, 3);
    }
    return make_tx(table, fs::path(path), false);
}

Status write_world_map(const WorldMap& map, const std::string& path)
{
    if (map.width < 1 || map.height < 1 || map.rgba.size() != size_t(map.width) * map.height * 4)
        return Status::failure("a world map holds width x height RGBA texels");
    OIIO::ImageSpec spec(map.width, map.height, 4, OIIO::TypeDesc::FLOAT);
    spec.attribute("ecoat:world_map", 1);
    OIIO::ImageBuf image(spec, OIIO::InitializePixels::No);
    image.set_pixels(OIIO::ROI(0, map.width, 0, map.height, 0, 1, 0, 4), OIIO::TypeDesc::FLOAT,
                     map.rgba.data());
    return make_tx(image, fs::path(path), false);
}

}  // namespace ecoat
