// The atlas (pack_pvt.h): the pages' layout, and the pages, each tile inside
// its gutter of wrapped edges.
#include <OpenImageIO/imagebuf.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "ecoat/contract.h"
#include "ecoat/log.h"
#include "ecoat/pack.h"
#include "pack_pvt.h"

namespace ecoat::pack {

using OIIO::ImageBuf;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

namespace {

Result<PageLayout> page_layout(int slots, int tw, int th, int page_size)
{
    PageLayout p;
    int max_cols = std::max(1, page_size / tw), max_rows = std::max(1, page_size / th);
    if (tw > page_size || th > page_size)
        return Result<PageLayout>::failure("tiles of " + std::to_string(tw) + "x" + std::to_string(th) +
                                           " px do not fit a texture page of " + std::to_string(page_size) +
                                           " px");
    int per_page_max = max_cols * max_rows;
    p.pages = (slots + per_page_max - 1) / per_page_max;
    if (p.pages > kMaxAtlasPages)
        return Result<PageLayout>::failure(std::to_string(slots) + " images of " + std::to_string(tw) + "x" +
                                           std::to_string(th) + " px need " + std::to_string(p.pages) +
                                           " texture pages of " + std::to_string(page_size) +
                                           " px, more than the " + std::to_string(kMaxAtlasPages) +
                                           " the shader addresses: use smaller tiles or a larger page size");
    // Small datasets: a square-ish single page, as compact as the tiles allow.
    int per_page = (slots + p.pages - 1) / p.pages;
    p.columns = std::min(max_cols, std::max(1, int(std::ceil(std::sqrt(double(per_page))))));
    p.rows = (per_page + p.columns - 1) / p.columns;
    p.slots_per_page = p.columns * p.rows;
    p.pages = (slots + p.slots_per_page - 1) / p.slots_per_page;
    return p;
}

}  // namespace

Result<AtlasLayout> atlas_layout(int slots, int tw, int th, int page_size)
{
    AtlasLayout a;
    a.tile_width = tw;
    a.tile_height = th;
    a.gutter_x = a.gutter_y = kAtlasGutter;
    auto power_of_two = [](int n) { return n >= 2 && (n & (n - 1)) == 0; };
    const std::string size = std::to_string(tw) + "x" + std::to_string(th) + " px";
    if (tw == 1 && th == 1) {
        // One texel: nothing to filter.
    } else if (!power_of_two(tw) || !power_of_two(th)) {
        a.why_not = "tiles of " + size + " are not a power of two";
    } else {
        auto wide = page_layout(slots, 2 * tw, 2 * th, page_size);
        if (wide) {
            a.pages = *wide;
            a.gutter_x = tw / 2;
            a.gutter_y = th / 2;
            a.mip = true;
            return a;
        }
        a.why_not = "with their MIP gutters (twice the tile) " + wide.error();
    }
    auto pages = page_layout(slots, tw + 2 * a.gutter_x, th + 2 * a.gutter_y, page_size);
    if (!pages) return Result<AtlasLayout>::failure(pages.error());
    a.pages = *pages;
    return a;
}

Result<std::vector<std::string>> write_atlas(const AtlasLayout& atlas, int slots, const TileSource& load,
                                             const TileVisitor& visit, PackFolder& folder)
{
    using R = Result<std::vector<std::string>>;
    const PageLayout& pl = atlas.pages;
    const int tw = atlas.tile_width, th = atlas.tile_height, gx = atlas.gutter_x, gy = atlas.gutter_y;
    const int pw = atlas.pitch_x(), ph = atlas.pitch_y();
    const size_t texels = size_t(tw) * th;
    Progress progress("packing", pl.pages);
    std::vector<std::string> names;
    std::vector<float> tiles;
    for (int p = 0; p < pl.pages; ++p) {
        int first = p * pl.slots_per_page, count = std::min(pl.slots_per_page, slots - first);
        if (Status st = load(first, count, tiles); !st) return R::failure(st.error());
        ImageSpec spec(atlas.page_width(), atlas.page_height(), 3, TypeDesc::HALF);
        ImageBuf page(spec, OIIO::InitializePixels::Yes);
        std::vector<float> framed(size_t(pw) * ph * 3);
        for (int k = 0; k < count; ++k) {
            const float* tile = tiles.data() + size_t(k) * texels * 3;
            visit(first + k, tile);
            // The tile inside its gutter of wrapped edges.
            for (int y = 0; y < ph; ++y)
                for (int x = 0; x < pw; ++x) {
                    const int sx = ((x - gx) % tw + tw) % tw, sy = ((y - gy) % th + th) % th;
                    for (int c = 0; c < 3; ++c)
                        framed[(size_t(y) * pw + x) * 3 + size_t(c)] =
                            tile[(size_t(sy) * tw + sx) * 3 + size_t(c)];
                }
            int x0 = (k % pl.columns) * pw, y0 = (k / pl.columns) * ph;
            page.set_pixels(OIIO::ROI(x0, x0 + pw, y0, y0 + ph, 0, 1, 0, 3), TypeDesc::FLOAT, framed.data());
        }
        std::string name = kAtlasPrefix + std::to_string(p) + kAtlasSuffix;
        if (Status st = folder.write_texture(page, name, true); !st) return R::failure(st.error());
        names.push_back(name);
        progress.step(p + 1);
    }
    return names;
}

}  // namespace ecoat::pack
