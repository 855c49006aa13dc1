// An OpenImageIO IOProxy over an AtomicFile (ecoat/atomic_file.h), for every
// image ecoat writes. Internal.
//
// Its writes never fail towards OpenImageIO: they report every byte taken and
// keep the first error in the AtomicFile, whose commit() then fails. That is
// how a full disk or a file-size limit stops an OpenEXR write instead of
// hanging it: OpenEXR 3.1's TiledOutputFile::writeTiles waits on a tile
// buffer's semaphore, writes the tile, then posts it; a write that throws
// skips the post, and the next writeTiles on the file (OpenImageIO writes the
// next row of tiles, or the next MIP level) waits on that semaphore for ever.
// A stream that does not throw never leaves a buffer taken.
#pragma once

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include "ecoat/atomic_file.h"

namespace ecoat {

class AtomicFileProxy final : public OIIO::Filesystem::IOProxy {
public:
    explicit AtomicFileProxy(AtomicFile& file) : IOProxy(file.target(), Write), file_(file) {}
    const char* proxytype() const override { return "ecoat_atomic"; }
    size_t write(const void* buf, size_t size) override
    {
        const size_t n = pwrite(buf, size, m_pos);
        m_pos += int64_t(n);
        return n;
    }
    size_t pwrite(const void* buf, size_t size, int64_t offset) override
    {
        (void)file_.pwrite(buf, size, offset);  // a failure is kept in file_
        return size;
    }
    size_t size() const override { return size_t(file_.size()); }

private:
    AtomicFile& file_;
};

/// The proxy as OpenImageIO's "oiio:ioproxy" attribute takes it (a pointer
/// to the pointer), for calls that take a configuration, not a proxy.
inline void set_ioproxy_attribute(OIIO::ImageSpec& config, OIIO::Filesystem::IOProxy* proxy)
{
    void* p = proxy;
    config.attribute("oiio:ioproxy", OIIO::TypeDesc::PTR, &p);
}

}  // namespace ecoat
