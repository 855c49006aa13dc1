// photo_tiles.cpp — matched photographs to tiles (see photo_tiles.h).
#include "capture/photo_tiles.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>

#include "capture/markers.h"
#include "core/workers.h"
#include "ecoat/log.h"

namespace ecoat::capture {

namespace {

// With `given` corners the photo's own geometry is not looked for; the
// corners used are returned in `used`.
Result<std::vector<float>> tile_of(const Table& table, const Row& row, const ImportImagesOptions& o,
                                   const ColorConverter& color, const std::array<Point2, 4>* given,
                                   std::array<Point2, 4>& used)
{
    using R = Result<std::vector<float>>;
    const std::string at = table.where(row);
    auto photo = read_photo(row.file, color, row.color_space.empty() ? o.color.color_space : row.color_space);
    if (!photo) return R::failure(at + ": " + photo.error());
    std::array<Point2, 4> corners;
    const double w = photo->width, h = photo->height;
    switch (given ? TileGeometry::Mode::corners : o.geometry.mode) {
        case TileGeometry::Mode::unset:  // import_images refuses it before any photo is read
            return R::failure(at + ": no rectification chosen");
        case TileGeometry::Mode::whole:
            corners = {Point2{0, 0}, Point2{w, 0}, Point2{w, h}, Point2{0, h}};
            break;
        case TileGeometry::Mode::crop: {
            auto [x, y, cw, ch] = o.geometry.crop;
            if (x < 0 || y < 0 || x + cw > w || y + ch > h)
                return R::failure(at + " (photo '" + row.file + "'): --crop lies outside the " +
                                  std::to_string(int(w)) + "x" + std::to_string(int(h)) + " photo");
            corners = {Point2{x, y}, Point2{x + cw, y}, Point2{x + cw, y + ch}, Point2{x, y + ch}};
            break;
        }
        case TileGeometry::Mode::corners:
            if (given) {
                corners = *given;
                break;
            }
            if (!row.has_corners)
                return R::failure(at + " (photo '" + row.file + "'): no corners in this row");
            corners = row.corners;
            break;
        case TileGeometry::Mode::markers: {
            auto m = find_markers(*photo);
            if (!m) return R::failure(at + " (photo '" + row.file + "'): " + m.error());
            auto c = tile_corners_from_markers(*m);
            if (!c) return R::failure(at + " (photo '" + row.file + "'): " + c.error());
            corners = *c;
            break;
        }
    }
    used = corners;
    auto tile = rectify(*photo, corners, o.tile_size);
    if (!tile) return R::failure(at + " (photo '" + row.file + "'): " + tile.error());
    const float inv = float(1.0 / row.exposure);
    for (float& v : *tile) v *= inv;
    return tile;
}

}  // namespace

Status tiles_of(const Table& table, const std::vector<int>& rows, const ImportImagesOptions& o,
                const ColorConverter& color, std::vector<std::vector<float>>& out, const std::string& what,
                const std::vector<std::array<Point2, 4>>& given, std::vector<std::array<Point2, 4>>& used)
{
    out.assign(rows.size(), {});
    used.assign(rows.size(), {});
    int threads = o.threads > 0 ? o.threads : int(std::max(1u, std::thread::hardware_concurrency()));
    std::atomic<size_t> next{0};
    std::atomic<long> done{0};
    std::mutex mutex;
    size_t failed_at = rows.size();
    std::string error;
    Progress progress(what, long(rows.size()));
    auto worker = [&] {
        for (size_t k; (k = next.fetch_add(1)) < rows.size();) {
            std::array<Point2, 4> corners{};
            auto t =
                tile_of(table, table.rows[rows[k]], o, color, given.empty() ? nullptr : &given[k], corners);
            std::lock_guard<std::mutex> lock(mutex);
            if (!t) {
                if (k < failed_at) failed_at = k, error = t.error();
                next = rows.size();  // stop the others
            } else {
                out[k] = t.take();
                used[k] = corners;
            }
            progress.step(++done);
        }
    };
    if (std::string failed = run_workers(threads, worker); !failed.empty() && error.empty())
        error = "cannot read the photos of '" + table.path + "': " + failed;
    if (!error.empty()) return Status::failure(error);
    return {};
}

}  // namespace ecoat::capture
