// pack_pvt.h — the pack's parts (ecoat/pack.h), internal to the library.
//
//   pack.cpp           the steps in order (pack_dataset, pack_dataset_file)
//   pack_folder.cpp    the output folder: what may be replaced, the folder
//                      the pack is built in, the record of every file
//   pack_atlas.cpp     the pages' layout and the pages, MIP levels included
//   pack_tables.cpp    the cells, corners, pattern and means, and Native's
//                      textures
//   pack_manifest.cpp  the manifest: written here, read by read_pack_manifest
#pragma once

#include <OpenImageIO/imagebuf.h>

#include <array>
#include <chrono>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "ecoat/closure_fit.h"
#include "ecoat/dataset.h"
#include "ecoat/lookup.h"
#include "ecoat/native_fit.h"
#include "ecoat/result.h"

namespace ecoat::pack {

// ---- Threads --------------------------------------------------------------

// A task on a thread of its own, joined before the next one starts and at the
// latest when it goes out of scope, so that a failure returns only once it
// has ended.
class Background {
public:
    Background() = default;
    Background(const Background&) = delete;
    Background& operator=(const Background&) = delete;
    ~Background() { wait(); }
    template <typename F>
    void start(F&& task)
    {
        wait();
        thread_ = std::thread(std::forward<F>(task));
    }
    void wait()
    {
        if (thread_.joinable()) thread_.join();
    }

private:
    std::thread thread_;
};

// ---- Stage timings ---------------------------------------------------------

/// Runs `task` and adds the wall seconds it took to `seconds`: the stages'
/// times that `--log-level debug` prints, to tell where a pack's time goes.
template <typename F>
void timed(double& seconds, F&& task)
{
    const auto start = std::chrono::steady_clock::now();
    task();
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

/// "name 1.23 s, name 0.45 s, ...", for the debug log.
std::string stage_times(const std::vector<std::pair<std::string, double>>& stages);

// ---- The folder (pack_folder.cpp) ------------------------------------------

/// Where a pack is built: a fresh folder beside the target (`--out`), moved
/// into place by finish(), removed if the pack fails. `--out` may name
/// nothing yet, an empty folder or an earlier ecoat pack; nothing ecoat did
/// not write is ever deleted.
class PackFolder {
public:
    explicit PackFolder(std::string out_dir) : out_dir_(std::move(out_dir)) {}
    PackFolder(const PackFolder&) = delete;
    PackFolder& operator=(const PackFolder&) = delete;
    ~PackFolder();  ///< removes the folder the pack was built in, unless finished

    /// Checks the target and makes the folder the pack is built in.
    Status open();
    /// `failure` as the pack's: its message names the target, not the
    /// folder the pack is built in.
    Status failed(const Status& failure) const;
    /// Writes `image` as the texture `name` (make_tx) and records its size
    /// and SHA-1 for the manifest.
    Status write_texture(const OIIO::ImageBuf& image, const std::string& name, bool mipmap);
    /// Records a file written into path(name) by other means.
    Status record(const std::string& name);
    std::filesystem::path path(const std::string& name) const { return dir_ / name; }
    /// What record() and write_texture() recorded: name -> {bytes, sha1}.
    const nlohmann::json& files() const { return files_; }
    /// Writes the manifest (last: its presence marks a complete pack) and
    /// moves the pack into place.
    Status finish(const nlohmann::json& manifest);
    const std::string& out_dir() const { return out_dir_; }

private:
    std::string out_dir_;
    std::filesystem::path target_, dir_;
    nlohmann::json files_ = nlohmann::json::object();
    bool finished_ = false;
};

// ---- The layout (pack_atlas.cpp) -------------------------------------------

/// Where the tiles go: pages of at most page_size^2 px, all of one size.
struct PageLayout {
    int columns = 1, rows = 1, slots_per_page = 1, pages = 1;
};

/// The atlas: each tile inside a gutter of its own wrapped edges. For
/// MIP-filtered lookups the gutter is half a tile, so that a tile's pitch is
/// twice the tile: with tiles of a power of two, each block of 2 x 2 periods
/// stays apart from its neighbours in every MIP level down to the one where
/// the tile is a texel, and each level's texels are exact box filters of the
/// periodic tile. Otherwise (tiles not a power of two, or more pages than the
/// shader addresses) the gutter is ECOAT_ATLAS_GUTTER and lookups read level
/// 0; `why_not` then says why (empty for one-texel tiles, their own mean).
struct AtlasLayout {
    PageLayout pages;
    int tile_width = 1, tile_height = 1;
    int gutter_x = 1, gutter_y = 1;
    bool mip = false;
    std::string why_not;
    int pitch_x() const { return tile_width + 2 * gutter_x; }  ///< a tile's, gutters included
    int pitch_y() const { return tile_height + 2 * gutter_y; }
    int page_width() const { return pages.columns * pitch_x(); }
    int page_height() const { return pages.rows * pitch_y(); }
};

Result<AtlasLayout> atlas_layout(int slots, int tile_width, int tile_height, int page_size);

/// Fills the texels of a run of slots (slot-major, [slot][y][x][rgb]).
using TileSource = std::function<Status(int first, int count, std::vector<float>& out)>;
/// Shown each slot's tile as its page is made, in slot order.
using TileVisitor = std::function<void(int slot, const float* tile)>;

/// Writes the atlas pages, one page of tiles loaded at a time; returns their
/// file names.
Result<std::vector<std::string>> write_atlas(const AtlasLayout& atlas, int slots, const TileSource& load,
                                             const TileVisitor& visit, PackFolder& folder);

// ---- The tables (pack_tables.cpp) ------------------------------------------

/// Each slot's mean over its tile, and the tile's texel pattern (each texel
/// over its slot's mean, averaged over the slots), gathered page by page: what
/// the closures are fitted to (closure_fit.h) and the pattern their base
/// follows in the shader.
class SlotMeans {
public:
    SlotMeans(int slots, int tile_width, int tile_height);
    void add(int slot, const float* tile);
    const std::vector<Rgb>& means() const { return means_; }
    /// The pattern, its mean 1 per channel (1 where no slot had light).
    std::vector<float> pattern() const;
    int tile_width() const { return tile_width_; }
    int tile_height() const { return tile_height_; }

private:
    int tile_width_, tile_height_;
    std::vector<Rgb> means_;
    std::vector<double> ratio_sum_;               // per texel and channel
    std::array<double, 3> ratio_count_{0, 0, 0};  // slots that had light, per channel
};

/// The size of the cells' and the corners' tables (ecoat/pack.h).
struct CellsSize {
    int width = 1, height = 1;
};
CellsSize cells_size(const Dataset& layout);

/// ecoat_means.exr's: slot s at texel (s % width, s / width).
struct MeansSize {
    int width = 1, height = 1;
};
MeansSize means_size(int slots);

/// The cells (the specular fix `lobe` applied to a BTF's), the corners, the
/// pattern and the means.
Status write_tables(const Dataset& layout, const SpecularLobe& lobe, const SlotMeans& means,
                    PackFolder& folder);

/// Native's textures; returns the manifest's "native" block.
Result<nlohmann::json> write_native(const NativeFit& fit, PackFolder& folder);

// ---- The manifest (pack_manifest.cpp) --------------------------------------

/// What the manifest describes.
struct PackContents {
    const Dataset& layout;
    const AtlasLayout& atlas;
    const std::vector<std::string>& pages;
    const SpecularLobe& lobe;
    const ClosureFit& fit;
    const nlohmann::json& native;
    const std::string& source_path;
};

/// The manifest: the shader's inputs that the pack decides, keyed by the
/// shader's own parameter names, and every file in `files`. Fails where the
/// inputs and the shader's list (osl/ecoat_inputs.h) disagree.
Result<nlohmann::json> manifest_json(const PackContents& contents, const nlohmann::json& files);

}  // namespace ecoat::pack
