// The atlas (pack_pvt.h): the pages' layout, and the pages, each tile inside
// its gutter of wrapped edges.
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/parallel.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "core/texture_file.h"
#include "ecoat/contract.h"
#include "ecoat/log.h"
#include "ecoat/pack.h"
#include "pack/pack_pvt.h"

namespace ecoat::pack {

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

namespace {

// ---- The pages ---------------------------------------------------------------
// Each page and its MIP levels are made here, not by maketx: every level down
// to the one where a tile's pitch is a texel is the tile's own, 2 x 2 box
// filtered, and is made tile by tile (a tile's pitch, not the page, is what
// each step reads), on every core. The arithmetic is maketx's (OpenImageIO's
// box filter, in float, from the level above), so that the texels are those
// maketx would write; the levels below, a few texels a tile, follow its rule
// for odd sizes too.

// Float RGB, [y][x][rgb].
struct FloatImage {
    int width = 0, height = 0;
    std::vector<float> texels;
    FloatImage() = default;
    FloatImage(int w, int h) : width(w), height(h), texels(size_t(w) * size_t(h) * 3, 0.f) {}
    float* at(int x, int y) { return texels.data() + (size_t(y) * size_t(width) + size_t(x)) * 3; }
    const float* at(int x, int y) const
    {
        return texels.data() + (size_t(y) * size_t(width) + size_t(x)) * 3;
    }
};

// Each side halved (rounded down, at least 1), each texel the mean of its
// 2 x 2 block, pairs along the rows first, as OpenImageIO's box filter takes
// them; on a side of 1 the pair is the texel twice.
FloatImage box_halve(const FloatImage& src)
{
    FloatImage dst(std::max(1, src.width / 2), std::max(1, src.height / 2));
    for (int y = 0; y < dst.height; ++y)
        for (int x = 0; x < dst.width; ++x) {
            const int x0 = 2 * x, x1 = std::min(2 * x + 1, src.width - 1);
            const int y0 = 2 * y, y1 = std::min(2 * y + 1, src.height - 1);
            const float *a0 = src.at(x0, y0), *a1 = src.at(x1, y0), *b0 = src.at(x0, y1),
                        *b1 = src.at(x1, y1);
            float* d = dst.at(x, y);
            for (int c = 0; c < 3; ++c) {
                const float row0 = 0.5f * (a0[c] + a1[c]), row1 = 0.5f * (b0[c] + b1[c]);
                d[c] = 0.5f * (row0 + row1);
            }
        }
    return dst;
}

// The next MIP level of a page as maketx makes it with its box filter: for
// even sides box_halve; otherwise the bilinear value at the smaller texel's
// centre, clamped at the edges.
FloatImage halve(const FloatImage& src)
{
    if (src.width % 2 == 0 && src.height % 2 == 0) return box_halve(src);
    FloatImage dst(std::max(1, src.width / 2), std::max(1, src.height / 2));
    auto locate = [](int i, int n_dst, int n_src, int& lo, int& hi) {
        const float at = ((float(i) + 0.5f) * (1.0f / float(n_dst))) * float(n_src) - 0.5f;
        const float f = std::floor(at);
        lo = std::clamp(int(f), 0, n_src - 1);
        hi = std::clamp(int(f) + 1, 0, n_src - 1);
        return at - f;
    };
    for (int y = 0; y < dst.height; ++y) {
        int y0, y1;
        const float t = locate(y, dst.height, src.height, y0, y1), t1 = 1.0f - t;
        for (int x = 0; x < dst.width; ++x) {
            int x0, x1;
            const float s = locate(x, dst.width, src.width, x0, x1), s1 = 1.0f - s;
            const float *p0 = src.at(x0, y0), *p1 = src.at(x1, y0), *p2 = src.at(x0, y1),
                        *p3 = src.at(x1, y1);
            float* d = dst.at(x, y);
            for (int c = 0; c < 3; ++c) d[c] = t1 * (p0[c] * s1 + p1[c] * s) + t * (p2[c] * s1 + p3[c] * s);
        }
    }
    return dst;
}

constexpr float kHalfMax = 65504.f;  // maketx clamps to half's range

// `from` in half, values beyond half's range clamped to it.
std::vector<std::uint16_t> to_half(const FloatImage& from)
{
    std::vector<float> clamped(from.texels);
    for (float& v : clamped) v = std::clamp(v, -kHalfMax, kHalfMax);
    std::vector<std::uint16_t> out(clamped.size());
    OIIO::convert_pixel_values(TypeDesc::FLOAT, clamped.data(), TypeDesc::HALF, out.data(), int(out.size()));
    return out;
}

// The cell of `width` x `height` texels at (x0, y0) of `to`: the periodic
// `tile` (texels of `texel_bytes`) from (gx, gy) back, wrapping.
template <typename T>
void frame(const T* tile, int tw, int th, int gx, int gy, T* to, int to_width, int x0, int y0, int width,
           int height)
{
    std::vector<size_t> from_x(static_cast<size_t>(width));
    for (int x = 0; x < width; ++x) from_x[size_t(x)] = size_t(((x - gx) % tw + tw) % tw) * 3;
    for (int y = 0; y < height; ++y) {
        const T* src = tile + size_t(((y - gy) % th + th) % th) * size_t(tw) * 3;
        T* row = to + (size_t(y0 + y) * size_t(to_width) + size_t(x0)) * 3;
        for (int x = 0; x < width; ++x) {
            const T* s = src + from_x[size_t(x)];
            row[3 * x] = s[0];
            row[3 * x + 1] = s[1];
            row[3 * x + 2] = s[2];
        }
    }
}

// One page's levels: level 0 alone, or every MIP level down to 1 x 1.
struct PageLevels {
    std::vector<HalfImage> levels;
    FloatImage last_tiled;  // the last level made tile by tile, in float
    int tiled = 0;          // its number
};

PageLevels page_levels(const AtlasLayout& atlas)
{
    PageLevels p;
    int w = atlas.page_width(), h = atlas.page_height();
    for (;;) {
        p.levels.push_back({w, h, std::vector<std::uint16_t>(size_t(w) * size_t(h) * 3, 0)});
        if (!atlas.mip || (w == 1 && h == 1)) break;
        w = std::max(1, w / 2);
        h = std::max(1, h / 2);
    }
    // A tile's pitch halves exactly while both its sides are even.
    const int pw = atlas.pitch_x(), ph = atlas.pitch_y();
    while (atlas.mip && ((pw >> p.tiled) % 2 == 0) && ((ph >> p.tiled) % 2 == 0)) ++p.tiled;
    if (p.tiled > 0) p.last_tiled = FloatImage(atlas.page_width() >> p.tiled, atlas.page_height() >> p.tiled);
    return p;
}

// Slot k of the page at every level made tile by tile. The cell of level L
// is the tile's own level L (box_halve, L times) framed by its gutter: with
// the gutter half the tile, each 2 x 2 block of a cell is a block of the
// periodic tile, the pairs at most swapped (float sums do not mind), so this
// is what the box filter makes of the page, at a quarter of the work.
void place_tile(const AtlasLayout& atlas, int k, const float* tile, PageLevels& page)
{
    FloatImage level(atlas.tile_width, atlas.tile_height);
    std::copy(tile, tile + level.texels.size(), level.texels.begin());
    std::vector<std::uint16_t> halves = to_half(level);
    OIIO::convert_pixel_values(TypeDesc::HALF, halves.data(), TypeDesc::FLOAT, level.texels.data(),
                               int(halves.size()));  // the values level 0 holds, as maketx reads them
    const int column = k % atlas.pages.columns, row = k / atlas.pages.columns;
    for (int at = 0;; ++at) {
        const int w = atlas.pitch_x() >> at, h = atlas.pitch_y() >> at;
        const int gx = atlas.gutter_x >> at, gy = atlas.gutter_y >> at;
        HalfImage& to = page.levels[size_t(at)];
        frame(halves.data(), level.width, level.height, gx, gy, to.texels.data(), to.width, column * w,
              row * h, w, h);
        if (at == page.tiled) {
            if (at > 0)
                frame(level.texels.data(), level.width, level.height, gx, gy, page.last_tiled.texels.data(),
                      page.last_tiled.width, column * w, row * h, w, h);
            break;
        }
        level = box_halve(level);
        halves = to_half(level);
    }
}

// The levels below the last one made tile by tile, and level 0's mean.
void finish_levels(PageLevels& page, float average[3])
{
    double sum[3] = {0, 0, 0};
    const FloatImage* mean_of = &page.last_tiled;
    FloatImage level0;
    if (page.tiled == 0) {  // no MIP levels: the mean from level 0 itself
        const HalfImage& top = page.levels[0];
        level0 = FloatImage(top.width, top.height);
        OIIO::convert_pixel_values(TypeDesc::HALF, top.texels.data(), TypeDesc::FLOAT, level0.texels.data(),
                                   int(top.texels.size()));
        mean_of = &level0;
    }
    for (size_t k = 0; k < mean_of->texels.size(); ++k) sum[k % 3] += mean_of->texels[k];
    const double n = double(mean_of->width) * double(mean_of->height);
    for (int c = 0; c < 3; ++c) average[c] = float(sum[c] / n);
    FloatImage level = page.last_tiled;
    for (size_t at = size_t(page.tiled) + 1; page.tiled > 0 && at < page.levels.size(); ++at) {
        level = halve(level);
        HalfImage& to = page.levels[at];
        to.texels = to_half(level);
    }
}

}  // namespace

Result<std::vector<std::string>> write_atlas(const AtlasLayout& atlas, int slots, const TileSource& load,
                                             const TileVisitor& visit, PackFolder& folder)
{
    using R = Result<std::vector<std::string>>;
    const PageLayout& pl = atlas.pages;
    const size_t values = size_t(atlas.tile_width) * size_t(atlas.tile_height) * 3;
    Progress progress("packing", pl.pages);
    std::vector<std::string> names;
    auto first_of = [&](int p) { return p * pl.slots_per_page; };
    auto count_of = [&](int p) { return std::min(pl.slots_per_page, slots - first_of(p)); };
    // A pipeline of pages, each stage on a thread of its own: while page p's
    // tiles are framed into its levels, page p+1's tiles are read and page
    // p-1 is compressed, written and read back for its record; then page p's
    // statistics are gathered (in slot order) while it goes to the writer.
    // The reading, the gathering and the hashing each run on one core:
    // overlapped with the framing and the writing instead of in turn with
    // them, they keep every core busy. Two pages of tiles and two pages of
    // levels are held, each reused for every other page rather than made
    // afresh.
    std::vector<float> tiles, next;
    PageLevels page, writing;
    Status loaded, written;
    // Each stage's wall seconds over the pages, each summed by its own thread
    // and read once they are joined.
    double reading = 0, waiting = 0, framing = 0, gathering = 0, filtering = 0, compressing = 0, hashing = 0;
    Background reader, gatherer, writer;  // after what they use: they end first
    auto read = [&](int p) {
        reader.start([&, p] { timed(reading, [&] { loaded = load(first_of(p), count_of(p), next); }); });
    };
    if (pl.pages > 0) read(0);
    for (int p = 0; p < pl.pages; ++p) {
        timed(waiting, [&] { reader.wait(); });
        if (!loaded) {
            writer.wait();  // the earlier page's failure first, as in page order
            return R::failure(!written ? written.error() : loaded.error());
        }
        timed(waiting, [&] { gatherer.wait(); });  // page p-1's tiles are free for page p+1's
        tiles.swap(next);
        if (p + 1 < pl.pages) read(p + 1);
        const int first = first_of(p), count = count_of(p);
        if (page.levels.empty()) {
            page = page_levels(atlas);
        } else if (count < pl.slots_per_page) {  // the empty cells of a last page are black
            for (HalfImage& level : page.levels)
                std::fill(level.texels.begin(), level.texels.end(), std::uint16_t{0});
            std::fill(page.last_tiled.texels.begin(), page.last_tiled.texels.end(), 0.f);
        }
        timed(framing, [&] {
            OIIO::parallel_for(0, count,
                               [&](int k) { place_tile(atlas, k, tiles.data() + size_t(k) * values, page); });
        });
        gatherer.start([&, first, count] {
            timed(gathering, [&] {
                for (int k = 0; k < count; ++k) visit(first + k, tiles.data() + size_t(k) * values);
            });
        });
        timed(waiting, [&] { writer.wait(); });
        if (!written) return R::failure(written.error());
        if (p > 0) progress.step(p);
        std::swap(page, writing);
        std::string name = kAtlasPrefix + std::to_string(p) + kAtlasSuffix;
        names.push_back(name);
        writer.start([&, name] {
            float average[3];
            timed(filtering, [&] { finish_levels(writing, average); });
            timed(compressing,
                  [&] { written = write_texture_levels(writing.levels, average, folder.path(name)); });
            if (!written) {
                written = folder.failed(written);
                return;
            }
            timed(hashing, [&] { written = folder.record(name); });
        });
    }
    gatherer.wait();
    writer.wait();
    if (!written) return R::failure(written.error());
    progress.step(pl.pages);
    // The main thread's own time is the framing and its waits; the other
    // stages overlap it, the writer the longest of them.
    log_debug("packed the pages: " + stage_times({{"reading the tiles", reading},
                                                  {"framing the levels (every core)", framing},
                                                  {"waiting for the other stages", waiting},
                                                  {"gathering statistics and fit sums", gathering},
                                                  {"the small MIP levels", filtering},
                                                  {"compressing and writing (every core)", compressing},
                                                  {"the SHA-1 read-back", hashing}}));
    return names;
}

}  // namespace ecoat::pack
