#include "core/texture_file.h"

#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>

#include <sys/statvfs.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/atomic_image.h"
#include "ecoat/atomic_file.h"

namespace ecoat {

namespace fs = std::filesystem;
using OIIO::ImageBuf;
using OIIO::ImageSpec;

namespace {

// Bytes free for this user in the folder holding `path`.
double free_bytes(const fs::path& dir)
{
    struct statvfs v {};
    if (::statvfs(dir.c_str(), &v) != 0) return -1.0;
    return double(v.f_bavail) * double(v.f_frsize);
}

// Lossless zip (deflate) at its fastest level: an atlas page is four times
// the tiles' texels (the MIP gutters), and level 1 writes it in about two
// thirds of the default level's time, for files 7% larger (docs/native.md).
constexpr const char* kCompression = "zip:1";
constexpr const char* kWrapModes = "clamp,clamp";

// The most a tiled texture of `spec` can take on disk: OpenEXR stores a tile
// uncompressed when compression would not shrink it, so the raw size of every
// MIP level, plus each tile's header and offset, bounds the file.
double texture_bytes_bound(const ImageSpec& spec, bool mipmap)
{
    constexpr int kTile = 64;  // maketx's default tile size
    double bytes = 65536.0;    // header
    for (int w = spec.width, h = spec.height;; w = std::max(1, w / 2), h = std::max(1, h / 2)) {
        const double tiles = std::ceil(w / double(kTile)) * std::ceil(h / double(kTile));
        bytes +=
            double(w) * h * double(spec.pixel_bytes()) + tiles * 28.0;  // edge tiles hold their part only
        if (!mipmap || (w == 1 && h == 1)) break;
    }
    return bytes;
}

// A clear message before the work where the disk surely cannot hold the
// texture; a disk that fills during the write (another process, a file-size
// limit) is caught by the AtomicFile (atomic_image.h).
Status check_room(const ImageSpec& spec, bool mipmap, const fs::path& target)
{
    const fs::path folder = target.parent_path().empty() ? fs::path(".") : target.parent_path();
    const double need = texture_bytes_bound(spec, mipmap), free = free_bytes(folder);
    if (free >= 0.0 && free < need) {
        std::ostringstream m;
        m.precision(3);
        m << "cannot write texture '" << target.filename().string() << "': the disk is full or nearly ("
          << free / 1e6 << " MB free, the texture may take up to " << need / 1e6 << " MB)";
        return Status::failure(m.str());
    }
    return {};
}

}  // namespace

Status make_tx(const ImageBuf& image, const fs::path& target, bool mipmap)
{
    if (Status st = check_room(image.spec(), mipmap, target); !st) return st;
    auto file = AtomicFile::open(target.string());
    if (!file) return Status::failure(file.error());
    AtomicFileProxy proxy(*file);
    ImageSpec config;
    config.attribute("maketx:fileformatname", "openexr");
    config.attribute("maketx:nomipmap", mipmap ? 0 : 1);
    config.attribute("maketx:filtername", "box");
    config.attribute("compression", kCompression);
    config.attribute("wrapmodes", kWrapModes);
    set_ioproxy_attribute(config, &proxy);
    std::ostringstream messages;
    if (!OIIO::ImageBufAlgo::make_texture(OIIO::ImageBufAlgo::MakeTxTexture, image, target.string(), config,
                                          &messages)) {
        // OpenImageIO 2.4's maketx writes the whole texture to the proxy, then
        // tries to rename a temporary file it never made: that failure alone
        // is expected.
        const std::string why = OIIO::geterror();
        if (why.find("Could not rename") == std::string::npos || proxy.size() == 0)
            file->fail(why + " " + messages.str());
    }
    return file->commit();
}

Status write_texture_levels(const std::vector<HalfImage>& levels, const float average[3],
                            const fs::path& target)
{
    if (levels.empty()) return Status::failure("cannot write texture '" + target.string() + "': no pixels");
    const bool mipmap = levels.size() > 1;
    ImageSpec spec(levels[0].width, levels[0].height, 3, OIIO::TypeDesc::HALF);
    spec.tile_width = spec.tile_height = 64;  // maketx's
    spec.attribute("compression", kCompression);
    spec.attribute("wrapmodes", kWrapModes);
    spec.attribute("textureformat", "Plain Texture");
    spec.attribute("fovcot", float(spec.width) / float(spec.height));
    spec.attribute("oiio:AverageColor",
                   OIIO::Strutil::fmt::format("{:g},{:g},{:g}", average[0], average[1], average[2]));
    spec.attribute("openexr:roundingmode", 0);            // ROUND_DOWN, as maketx
    if (!mipmap) spec.attribute("openexr:levelmode", 0);  // ONE_LEVEL
    if (Status st = check_room(spec, mipmap, target); !st) return st;
    auto file = AtomicFile::open(target.string());
    if (!file) return Status::failure(file.error());
    AtomicFileProxy proxy(*file);
    auto out = OIIO::ImageOutput::create("openexr");
    if (!out) return Status::failure("cannot write texture '" + target.string() + "': " + OIIO::geterror());
    out->set_ioproxy(&proxy);
    // Each level's tiles go to OpenEXR at once, which compresses them on
    // every core.
    bool ok = out->open(target.string(), spec, OIIO::ImageOutput::Create);
    for (size_t level = 0; ok && level < levels.size(); ++level) {
        const HalfImage& image = levels[level];
        ImageSpec level_spec = spec;
        level_spec.width = level_spec.full_width = image.width;
        level_spec.height = level_spec.full_height = image.height;
        if (level > 0) ok = out->open(target.string(), level_spec, OIIO::ImageOutput::AppendMIPLevel);
        ok = ok && out->write_image(OIIO::TypeDesc::HALF, image.texels.data());
    }
    ok = out->close() && ok;
    if (!ok) file->fail(out->geterror());
    return file->commit();
}

}  // namespace ecoat
