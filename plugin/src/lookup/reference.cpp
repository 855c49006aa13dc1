#include "ecoat/reference.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/atomic_image.h"

namespace ecoat {

namespace fs = std::filesystem;

Image render_sphere(const Evaluator& coating, int size, Vec3 to_light, double tiles)
{
    Image img;
    img.width = img.height = size;
    img.rgb.assign(size_t(size) * size * 3, 0.f);
    const Vec3 wl = normalize(to_light), wv_world{0, 0, 1};
    std::vector<LookupQuery> queries;
    std::vector<size_t> where;
    std::vector<double> cosines;
    for (int y = 0; y < size; ++y)
        for (int x = 0; x < size; ++x) {
            double px = 2.0 * (x + 0.5) / size - 1.0, py = 1.0 - 2.0 * (y + 0.5) / size;
            double r2 = px * px + py * py;
            if (r2 >= 1.0) continue;
            Vec3 n{px, py, std::sqrt(1.0 - r2)};
            // Longitude about the world y axis, latitude from it.
            double lon = std::atan2(n.x, n.z), lat = std::acos(std::clamp(n.y, -1.0, 1.0));
            Vec3 t = normalize(Vec3{std::cos(lon), 0.0, -std::sin(lon)});
            Vec3 b = cross(n, t);
            auto local = [&](Vec3 w) { return Vec3{dot(w, t), dot(w, b), dot(w, n)}; };
            Vec3 wi = local(wl), wv = local(wv_world);
            if (wi.z <= 0.0 || wv.z <= 0.0) continue;
            double u = (lon / (2.0 * kPi) + 0.5) * tiles, v = lat / kPi * tiles * 0.5;
            queries.push_back({wi, wv, u, v});
            where.push_back(size_t(y) * size + x);
            cosines.push_back(wi.z);
        }
    std::vector<Rgb> out(queries.size());
    evaluate_batch(coating, queries, out);
    for (size_t k = 0; k < out.size(); ++k) {
        float* p = img.rgb.data() + where[k] * 3;
        p[0] = float(out[k].r * cosines[k]);
        p[1] = float(out[k].g * cosines[k]);
        p[2] = float(out[k].b * cosines[k]);
    }
    return img;
}

Status write_preview_png(const Image& image, const std::string& path)
{
    OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::FLOAT);
    OIIO::ImageBuf buf(spec, const_cast<float*>(image.rgb.data()));
    // Exposure: the 99th percentile of the lit pixels to white; glints clip.
    std::vector<float> lum;
    for (size_t k = 0; k + 2 < image.rgb.size(); k += 3) {
        float l = 0.2126f * image.rgb[k] + 0.7152f * image.rgb[k + 1] + 0.0722f * image.rgb[k + 2];
        if (l > 0.f) lum.push_back(l);
    }
    float scale = 1.f;
    if (!lum.empty()) {
        size_t at = std::min(lum.size() - 1, size_t(0.99 * double(lum.size())));
        std::nth_element(lum.begin(), lum.begin() + long(at), lum.end());
        if (lum[at] > 0.f) scale = 1.f / lum[at];
    }
    OIIO::ImageBuf scaled = OIIO::ImageBufAlgo::mul(buf, scale);
    OIIO::ImageBuf display = OIIO::ImageBufAlgo::colorconvert(scaled, "linear", "sRGB");
    if (display.has_error()) return Status::failure("preview '" + path + "': " + display.geterror());
    auto file = AtomicFile::open(path);
    if (!file) return Status::failure(file.error());
    AtomicFileProxy proxy(*file);
    // Marks the file as ecoat's, so that a later thumbnail may replace it.
    display.specmod().attribute("ecoat:thumbnail", "1");
    display.set_write_ioproxy(&proxy);
    if (!display.write(path, OIIO::TypeDesc::UINT8, "png")) file->fail(display.geterror());
    return file->commit();
}

}  // namespace ecoat
