#include "texture_file.h"

#include <OpenImageIO/imagebufalgo.h>

#include <sys/statvfs.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "atomic_image.h"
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

}  // namespace

Status make_tx(const ImageBuf& image, const fs::path& target, bool mipmap)
{
    // A clear message before the work where the disk surely cannot hold the
    // texture; a disk that fills during the write (another process, a
    // file-size limit) is caught by the AtomicFile (atomic_image.h).
    const fs::path folder = target.parent_path().empty() ? fs::path(".") : target.parent_path();
    const double need = texture_bytes_bound(image.spec(), mipmap), free = free_bytes(folder);
    if (free >= 0.0 && free < need) {
        std::ostringstream m;
        m.precision(3);
        m << "cannot write texture '" << target.filename().string() << "': the disk is full or nearly ("
          << free / 1e6 << " MB free, the texture may take up to " << need / 1e6 << " MB)";
        return Status::failure(m.str());
    }
    auto file = AtomicFile::open(target.string());
    if (!file) return Status::failure(file.error());
    AtomicFileProxy proxy(*file);
    ImageSpec config;
    config.attribute("maketx:fileformatname", "openexr");
    config.attribute("maketx:nomipmap", mipmap ? 0 : 1);
    config.attribute("maketx:filtername", "box");
    config.attribute("compression", "zip");
    config.attribute("wrapmodes", "clamp,clamp");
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

}  // namespace ecoat
