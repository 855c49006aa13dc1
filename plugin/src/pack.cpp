#include "ecoat/pack.h"
#include "ecoat/shader_inputs.h"

#include <OpenImageIO/hash.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/strutil.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "atomic_image.h"
#include "ecoat/atomic_file.h"
#include "ecoat/closure_fit.h"
#include "ecoat/log.h"
#include "ecoat/native_fit.h"
#include "ecoat/pack_manifest.h"
#include "texture_file.h"

namespace ecoat {

namespace fs = std::filesystem;
using OIIO::ImageBuf;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

namespace {

// ---- The output folder -------------------------------------------------------
// `--out` may name nothing yet, an empty folder or an earlier ecoat pack; a
// pack is replaced by rename from a fresh folder beside it, and nothing that
// ecoat did not write is ever deleted.

// Native's textures (pack.h), each named once.

// The names ecoat writes into a pack folder (pack.h), and its temporaries.
bool is_pack_file_name(const std::string& name)
{
    if (name == kPackManifestFile || name == kCellsFile || name == kCornersFile || name == kPatternFile ||
        name == kMeansFile || name == kFlakeNormalFile || name == kFlakeColorFile ||
        name == kFlakeRoughnessFile || name == kViewColorFile)
        return true;
    const std::string prefix = kAtlasPrefix, suffix = kAtlasSuffix;
    if (name.size() <= prefix.size() + suffix.size() || name.rfind(prefix, 0) != 0 ||
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
        return false;
    const std::string number = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
    return number.find_first_not_of("0123456789") == std::string::npos;
}

// Entries of `dir` that ecoat did not write. An ecoat pack is recognised by
// its manifest (read_pack_manifest: a regular file, every value checked):
// the names its "files" lists (and the
// manifest) are ecoat's, nothing else; where the manifest does not parse (a
// damaged pack, or one whose manifest is gone: the add-on's cache remakes
// such packs) ecoat's own file names. Symbolic links are never ecoat's.
// Fails when the folder cannot be listed.
Result<std::vector<std::string>> foreign_entries(const fs::path& dir)
{
    using R = Result<std::vector<std::string>>;
    std::error_code ec;
    std::vector<std::string> foreign;
    std::vector<std::string> listed;
    auto manifest = read_pack_manifest(dir);
    const bool parsed = manifest.ok();
    if (parsed) {
        listed = manifest->files;
        listed.push_back(kPackManifestFile);
    }
    std::vector<std::string> names;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
        names.push_back(it->path().filename().string());
        std::error_code st_ec;
        const bool regular = fs::is_regular_file(it->symlink_status(st_ec));
        const std::string& name = names.back();
        const bool ours =
            parsed ? std::find(listed.begin(), listed.end(), name) != listed.end() : is_pack_file_name(name);
        if (!regular || !ours) foreign.push_back(name);
    }
    if (ec) return R::failure(ec.message());
    return foreign;
}

// Removes what ecoat wrote in a folder that holds only that; anything else
// stays, and so does the folder.
void remove_pack_folder(const fs::path& dir)
{
    std::error_code ec;
    auto foreign = foreign_entries(dir);
    if (!foreign || !foreign->empty()) return;
    std::vector<fs::path> files;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
        files.push_back(it->path());
    for (const auto& f : files) fs::remove(f, ec);
    fs::remove(dir, ec);  // only if now empty
}

// Where a pack goes: the absolute target, checked to be absent, an empty folder
// or an ecoat pack (a folder holding only ecoat's files).
Result<fs::path> pack_target(const std::string& out_dir)
{
    using R = Result<fs::path>;
    std::error_code ec;
    fs::path target = fs::absolute(out_dir, ec).lexically_normal();
    if (ec) return R::failure("cannot pack into '" + out_dir + "': " + ec.message());
    if (target.filename().empty()) target = target.parent_path();  // "dir/" or "."
    if (target == target.root_path())
        return R::failure("cannot pack into '" + out_dir + "': a pack needs a folder of its own");
    // The folder one works in (or one above it) is never replaced: `--out .`.
    const fs::path cwd = fs::current_path(ec).lexically_normal();
    if (!ec) {
        auto [t, c] = std::mismatch(target.begin(), target.end(), cwd.begin(), cwd.end());
        if (t == target.end())
            return R::failure("cannot pack into '" + out_dir +
                              "': it is the current folder or holds it; name a folder of its own");
    }
    const fs::file_status st = fs::symlink_status(target, ec);
    if (!fs::exists(st)) return target;
    const std::string refused = "cannot pack into '" + out_dir + "': ";
    if (fs::is_symlink(st))
        return R::failure(refused + "it is a symbolic link; name a new folder or an ecoat pack");
    if (!fs::is_directory(st))
        return R::failure(refused + "it is a file, not a folder; name a new folder or an ecoat pack");
    auto foreign = foreign_entries(target);
    if (!foreign) return R::failure(refused + foreign.error());
    if (!foreign->empty()) {
        std::string names;
        for (size_t k = 0; k < foreign->size() && k < 3; ++k) names += (k ? ", " : "") + (*foreign)[k];
        if (foreign->size() > 3) names += ", ...";
        return R::failure(refused + "the folder exists and is not an ecoat pack (it holds " + names +
                          "); ecoat replaces only its own packs: name a new or empty folder");
    }
    // Only ecoat's own file names are left: a pack, or one whose manifest is
    // gone or damaged (the add-on's cache remakes such packs); replacing it
    // deletes nothing ecoat did not write.
    return target;
}

// A fresh temporary folder beside the target, named as the add-on expects
// (.partial-NAME-PID, removed when it cancels a job). Left-overs of packs
// into the same target whose process is gone are removed first.
Result<fs::path> make_partial_folder(const fs::path& target, const std::string& out_dir)
{
    std::error_code ec;
    const fs::path parent = target.parent_path();
    fs::create_directories(parent, ec);
    if (ec)
        return Result<fs::path>::failure("cannot create folder '" + parent.string() + "': " + ec.message());
    const std::string prefix = ".partial-" + target.filename().string() + "-";
    std::vector<fs::path> stale;
    for (fs::directory_iterator it(parent, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string name = it->path().filename().string();
        if (name.rfind(prefix, 0) != 0) continue;
        const std::string pid = name.substr(prefix.size());
        if (pid.empty() || pid.find_first_not_of("0123456789") != std::string::npos) continue;
        const long id = std::strtol(pid.c_str(), nullptr, 10);
        if (id == ::getpid() || (::kill(pid_t(id), 0) != 0 && errno == ESRCH)) stale.push_back(it->path());
    }
    for (const auto& p : stale) remove_pack_folder(p);
    fs::path dir = parent / (prefix + std::to_string(::getpid()));
    if (!fs::create_directory(dir, ec) || ec)
        return Result<fs::path>::failure(
            "cannot pack into '" + out_dir + "': cannot create folder '" + dir.string() +
            "': " + (ec ? ec.message() : "it exists and holds files ecoat did not write"));
    register_temporary(dir);  // removed if the process is told to stop
    return dir;
}

// Moves the finished pack into place (place_folder): renamed where nothing
// is, moved file by file into an empty folder (which keeps its mode and
// owner), atomically exchanged with an earlier pack (whose files are then
// removed).
Status move_pack_into_place(const fs::path& dir, const fs::path& target, const std::string& out_dir)
{
    if (auto checked = pack_target(out_dir); !checked) return Status::failure(checked.error());
    return place_folder(dir, target, kPackManifestFile, [](const fs::path& old) { remove_pack_folder(old); });
}

// ---- Checked writes --------------------------------------------------------

// Bytes free for this user in the folder holding `path`.
double free_bytes(const fs::path& dir)
{
    struct statvfs v {};
    if (::statvfs(dir.c_str(), &v) != 0) return -1.0;
    return double(v.f_bavail) * double(v.f_frsize);
}

// One axis of the grid as the shader's inputs NAME_kind, NAME_count and
// NAME_step (a fixed axis has no step; 1 keeps the shader's division defined).
void add_axis_inputs(nlohmann::json& inputs, const std::string& name, const Axis& a)
{
    inputs[name + "_kind"] = static_cast<int>(a.kind);
    inputs[name + "_count"] = a.count;
    inputs[name + "_step"] = a.step > 0.0 ? a.step : 1.0;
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

namespace {

// Size and SHA-1 of a file the pack wrote, read back from the disk: the
// manifest records them so that a reader can tell a complete file from a
// truncated, emptied or zeroed one.
Result<nlohmann::json> file_record(const fs::path& path)
{
    std::ifstream in(path, std::ios::binary);
    OIIO::SHA1 sha;
    std::vector<char> block(1 << 20);
    size_t bytes = 0;
    while (in) {
        in.read(block.data(), std::streamsize(block.size()));
        const auto got = size_t(in.gcount());
        sha.append(block.data(), got);
        bytes += got;
    }
    if (!in.eof() || bytes == 0)
        return Result<nlohmann::json>::failure("cannot read back '" + path.string() + "' after writing it");
    return nlohmann::json{{"bytes", bytes}, {"sha1", OIIO::Strutil::lower(sha.digest())}};
}

// Where the tiles go: pages of at most page_size^2 px, all of one size.
struct PageLayout {
    int columns = 1, rows = 1, slots_per_page = 1, pages = 1;
};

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

// The atlas: each tile inside a gutter of its own wrapped edges. For
// MIP-filtered lookups the gutter is half a tile, so that a tile's pitch is
// twice the tile: with tiles of a power of two, each block of 2 x 2 periods
// stays apart from its neighbours in every MIP level down to the one where
// the tile is a texel, and each level's texels are exact box filters of the
// periodic tile. Otherwise (tiles not a power of two, or more pages than the
// shader addresses) the gutter is ECOAT_ATLAS_GUTTER and lookups read level
// 0; `why_not` then says why (empty for one-texel tiles, their own mean).
struct AtlasLayout {
    PageLayout pages;
    int gutter_x = kAtlasGutter, gutter_y = kAtlasGutter;
    bool mip = false;
    std::string why_not;
};

constexpr int kMeansWidth = 256;  // slots per row of ecoat_means.exr

Result<AtlasLayout> atlas_layout(int slots, int tw, int th, int page_size)
{
    AtlasLayout a;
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

// Each slot's mean over its tile, and the tile's texel pattern (each texel
// over its slot's mean, averaged over the slots), gathered page by page: what
// the closures are fitted to (closure_fit.h) and the pattern their base
// follows in the shader.
struct SlotMeans {
    std::vector<Rgb> means;
    std::vector<double> ratio_sum;               // per texel and channel
    std::array<double, 3> ratio_count{0, 0, 0};  // slots that had light, per channel
    void add(int slot, const float* tile, size_t texels)
    {
        std::array<double, 3> s{0, 0, 0};
        for (size_t k = 0; k < texels; ++k)
            for (int c = 0; c < 3; ++c) s[c] += tile[k * 3 + c];
        means[size_t(slot)] = {float(s[0] / double(texels)), float(s[1] / double(texels)),
                               float(s[2] / double(texels))};
        if (ratio_sum.empty()) ratio_sum.assign(texels * 3, 0.0);
        for (int c = 0; c < 3; ++c) {
            const double mean = s[size_t(c)] / double(texels);
            if (mean <= 1e-9) continue;
            for (size_t k = 0; k < texels; ++k)
                ratio_sum[k * 3 + size_t(c)] += tile[k * 3 + size_t(c)] / mean;
            ratio_count[size_t(c)] += 1.0;
        }
    }
    // The pattern, its mean 1 per channel (1 where no slot had light).
    std::vector<float> pattern(size_t texels) const
    {
        std::vector<float> p(texels * 3, 1.f);
        for (int c = 0; c < 3; ++c) {
            if (ratio_count[size_t(c)] <= 0.0) continue;
            double total = 0.0;
            for (size_t k = 0; k < texels; ++k) total += ratio_sum[k * 3 + size_t(c)];
            // At most 16 times the mean (a glint), then the mean made 1 again.
            double clipped = 0.0;
            for (size_t k = 0; k < texels; ++k) {
                const double v = std::min(16.0, ratio_sum[k * 3 + size_t(c)] * double(texels) / total);
                p[k * 3 + size_t(c)] = float(v);
                clipped += v;
            }
            for (size_t k = 0; k < texels; ++k)
                p[k * 3 + size_t(c)] = float(p[k * 3 + size_t(c)] * double(texels) / clipped);
        }
        return p;
    }
};

// Native's textures (native_fit.h) and the manifest's "native" block. The
// tile's rows are stored bottom row first: Blender's Image Texture reads
// v = 0 at an image's last row, where OpenImageIO (the OSL shader's
// texture()) reads its first, so the same tile coordinates show the same
// texel in both.
using TextureWriter = std::function<Status(const ImageBuf&, const std::string&, bool)>;

Result<nlohmann::json> write_native(const NativeFit& fit, const TextureWriter& write)
{
    using R = Result<nlohmann::json>;
    const int w = fit.width, h = fit.height;
    ImageBuf normal(ImageSpec(w, h, 3, TypeDesc::HALF), OIIO::InitializePixels::Yes);
    ImageBuf colour(ImageSpec(w, h, 3, TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
    ImageBuf roughness(ImageSpec(w, h, 3, TypeDesc::HALF), OIIO::InitializePixels::Yes);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const FlakeTexel& f = fit.flakes[size_t(y) * size_t(w) + size_t(x)];
            const int row = h - 1 - y;
            // Blender's Normal Map: rgb = n / 2 + 1/2 in (tangent, bitangent, normal).
            const float n[3] = {float(0.5 * f.normal.x + 0.5), float(0.5 * f.normal.y + 0.5),
                                float(0.5 * f.normal.z + 0.5)};
            const float c[3] = {f.color.r, f.color.g, f.color.b};
            const float r[3] = {float(f.roughness), float(f.roughness), float(f.roughness)};
            normal.setpixel(x, row, n, 3);
            colour.setpixel(x, row, c, 3);
            roughness.setpixel(x, row, r, 3);
        }
    ImageBuf view(ImageSpec(int(fit.view_color.size()), 1, 3, TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
    for (size_t k = 0; k < fit.view_color.size(); ++k) {
        const float v[3] = {fit.view_color[k].r, fit.view_color[k].g, fit.view_color[k].b};
        view.setpixel(int(k), 0, v, 3);
    }
    for (const auto& [image, name] : {std::pair{&normal, kFlakeNormalFile},
                                      {&colour, kFlakeColorFile},
                                      {&roughness, kFlakeRoughnessFile},
                                      {&view, kViewColorFile}})
        if (Status st = write(*image, name, false); !st) return R::failure(st.error());
    const ClosureFit& b = fit.base;
    return nlohmann::json{
        {"flake_normal", kFlakeNormalFile},
        {"flake_color", kFlakeColorFile},
        {"flake_roughness", kFlakeRoughnessFile},
        {"view_color", kViewColorFile},
        {"view_color_width", int(fit.view_color.size())},
        {"tile_width", w},
        {"tile_height", h},
        {"diffuse_albedo", {b.diffuse.r, b.diffuse.g, b.diffuse.b}},
        {"glossy_color", {b.glossy.r, b.glossy.g, b.glossy.b}},
        {"glossy_roughness", b.glossy_roughness},
        {"coat_weight", b.coat_weight},
        {"coat_ior", b.coat_ior},
        {"coat_roughness", b.coat_roughness},
    };
}

// Writes the pages, the cell table and the manifest; `load` fills the texels
// of a run of slots (slot-major), so only one page's worth is held at a time.
using TileSource = std::function<Status(int first, int count, std::vector<float>& out)>;

Status pack_pages(const Dataset& layout, const TileSource& load, const std::string& out_dir,
                  const std::string& source_path, const LookupOptions& options, const PackOptions& pack)
{
    const Dataset& d = layout;
    const bool btf = d.header.plan.representation == Representation::btf;
    const SpecularLobe lobe = options.resolve(d.header);
    const int tw = d.header.tile_width, th = d.header.tile_height;
    auto atlas = atlas_layout(d.slot_count(), tw, th, pack.page_size);
    if (!atlas) return Status::failure("cannot pack into '" + out_dir + "': " + atlas.error());
    const PageLayout& pl = atlas->pages;
    const int gx = atlas->gutter_x, gy = atlas->gutter_y;
    const int pw = tw + 2 * gx, ph = th + 2 * gy;  // a tile's pitch, gutters included
    if (!atlas->why_not.empty())
        log_warning("packing " + out_dir + " without MIP-filtered lookups: " + atlas->why_not +
                    "; a distant tile still blends into its mean, a near one is read at full resolution");

    // Everything is written into a fresh folder beside the target, renamed into
    // place at the end: a failure never leaves a half-written pack behind.
    std::error_code ec;
    auto checked_target = pack_target(out_dir);
    if (!checked_target) return Status::failure(checked_target.error());
    const fs::path target = *checked_target;
    auto partial = make_partial_folder(target, out_dir);
    if (!partial) return Status::failure(partial.error());
    const fs::path dir = *partial;
    struct Cleanup {
        fs::path path;
        bool keep = false;
        ~Cleanup()
        {
            if (!keep) remove_pack_folder(path);
            unregister_temporary(path);
        }
    } cleanup{dir};
    // Messages name the pack's folder, not the temporary one it is built in.
    auto in_pack = [&](const Status& st) {
        std::string why = st.error();
        for (size_t at; (at = why.find(dir.string())) != std::string::npos;)
            why.replace(at, dir.string().size(), target.string());
        return Status::failure("cannot pack into '" + out_dir + "': " + why);
    };

    log_info("packing " + std::to_string(d.slot_count()) + " images into " + std::to_string(pl.pages) +
             " page(s) in " + out_dir);
    Progress progress("packing", pl.pages);
    SlotMeans stats;
    stats.means.resize(size_t(d.slot_count()));
    const size_t texels = size_t(tw) * th;
    nlohmann::json page_names = nlohmann::json::array();
    nlohmann::json files = nlohmann::json::object();
    // Each texture is written, read back, and its size and SHA-1 recorded.
    auto write_texture = [&](const ImageBuf& image, const std::string& name, bool mipmap) {
        if (Status st = make_tx(image, dir / name, mipmap); !st) return in_pack(st);
        auto record = file_record(dir / name);
        if (!record) return in_pack(Status::failure(record.error()));
        files[name] = *record;
        return Status{};
    };
    NativeAccumulator native(d.plan, tw, th, lobe);
    std::vector<Rgb> lows(size_t(d.slot_count()));
    std::vector<float> tiles;
    for (int p = 0; p < pl.pages; ++p) {
        int first = p * pl.slots_per_page, count = std::min(pl.slots_per_page, d.slot_count() - first);
        if (Status st = load(first, count, tiles); !st) return st;
        ImageSpec spec(pl.columns * pw, pl.rows * ph, 3, TypeDesc::HALF);
        ImageBuf page(spec, OIIO::InitializePixels::Yes);
        std::vector<float> framed(size_t(pw) * ph * 3);
        for (int k = 0; k < count; ++k) {
            const float* tile = tiles.data() + size_t(k) * texels * 3;
            stats.add(first + k, tile, texels);
            lows[size_t(first + k)] = lower_envelope(tile, texels);
            native.add(first + k, tile, lows[size_t(first + k)]);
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
        if (Status st = write_texture(page, name, true); !st) return st;
        page_names.push_back(name);
        progress.step(p + 1);
    }

    const AngularGrid& g = d.plan.grid;
    const int cw = btf ? kBtfDirections : g.theta_h.count;
    const int ch = btf ? kBtfDirections : g.cell_count() / g.theta_h.count;
    {
        ImageSpec spec(cw, ch, 3, TypeDesc::FLOAT);
        ImageBuf cells(spec, OIIO::InitializePixels::Yes);
        if (btf) {
            const std::vector<int> shown = btf_shown_slots(d.plan, lobe);
            for (int i = 0; i < kBtfDirections; ++i)
                for (int v = 0; v < kBtfDirections; ++v) {
                    float px[3] = {float(shown[i * kBtfDirections + v]), float(shown[i * kBtfDirections + v]),
                                   0.f};
                    cells.setpixel(v, i, px, 3);
                }
        } else {
            for (int ih = 0; ih < g.theta_h.count; ++ih)
                for (int rest = 0; rest < ch; ++rest) {
                    int cell = ih * ch + rest;  // cell_index: theta_h is the slowest axis
                    float px[3] = {float(d.plan.cell_slot[cell]), float(d.plan.nearest_slot[cell]), 0.f};
                    cells.setpixel(ih, rest, px, 3);
                }
        }
        if (Status st = write_texture(cells, kCellsFile, false); !st) return st;
    }
    {
        // The corners: per cell, the slots of the 2 x 2 cells from it along
        // the grid's first two axes that vary, so that the shader reads the
        // slots of four corners of its interpolation at once (a BTF: one
        // texel, unused).
        ImageBuf corners(ImageSpec(btf ? 1 : cw, btf ? 1 : ch, 4, TypeDesc::FLOAT),
                         OIIO::InitializePixels::Yes);
        const float none[4] = {-1.f, -1.f, -1.f, -1.f};
        if (btf) corners.setpixel(0, 0, none, 4);
        const Axis* axes[4] = {&g.theta_h, &g.theta_d, &g.phi_d, &g.phi_h};
        int first[2] = {-1, -1};
        for (int k = 0, n = 0; k < 4 && n < 2; ++k)
            if (axes[k]->count > 1) first[n++] = k;
        for (int cell = 0; !btf && cell < g.cell_count(); ++cell) {
            int idx[4] = {cell / (g.theta_d.count * g.phi_d.count * g.phi_h.count),
                          cell / (g.phi_d.count * g.phi_h.count) % g.theta_d.count,
                          cell / g.phi_h.count % g.phi_d.count, cell % g.phi_h.count};
            float px[4];
            for (int q = 0; q < 4; ++q) {
                int at[4] = {idx[0], idx[1], idx[2], idx[3]};
                bool inside = true;
                for (int j = 0; j < 2; ++j) {
                    if (!((q >> j) & 1)) continue;
                    const int k = first[j];
                    if (k < 0) {
                        inside = false;
                        continue;
                    }
                    at[k] += 1;  // the upper neighbour, as the lookup's locate() takes it
                    if (at[k] == axes[k]->count) {
                        if (axes[k]->kind == AxisKind::periodic)
                            at[k] = 0;
                        else
                            inside = false;
                    }
                }
                px[q] =
                    inside ? float(d.plan.cell_slot[size_t(g.cell_index(at[0], at[1], at[2], at[3]))]) : -1.f;
            }
            corners.setpixel(idx[0], cell % ch, px, 4);
        }
        if (Status st = write_texture(corners, kCornersFile, false); !st) return st;
    }
    {
        ImageBuf pattern(ImageSpec(tw, th, 3, TypeDesc::HALF), OIIO::InitializePixels::Yes);
        const std::vector<float> p = stats.pattern(texels);
        pattern.set_pixels(OIIO::ROI(0, tw, 0, th, 0, 1, 0, 3), TypeDesc::FLOAT, p.data());
        if (Status st = write_texture(pattern, kPatternFile, true); !st) return st;
    }
    // Each slot's mean, slot s at texel (s % width, s / width): what a tile
    // seen from afar blends into.
    const int mw = std::min(d.slot_count(), kMeansWidth), mh = (d.slot_count() + mw - 1) / mw;
    {
        ImageBuf means(ImageSpec(mw, mh, 3, TypeDesc::FLOAT), OIIO::InitializePixels::Yes);
        for (int slot = 0; slot < d.slot_count(); ++slot) {
            const Rgb& m = stats.means[size_t(slot)];
            const float px[3] = {m.r, m.g, m.b};
            means.setpixel(slot % mw, slot / mw, px, 3);
        }
        if (Status st = write_texture(means, kMeansFile, false); !st) return st;
    }

    // Cycles' own closures fitted to each image's lower envelope: the
    // shader's emission adds what they miss (never negative where the data is
    // above the envelope), Native's flakes add it per texel.
    const ClosureFit fit = fit_base(layout, lows, options);
    log_info(closure_fit_summary(fit));
    const NativeFit flakes = native.finish(fit, lows);
    auto native_inputs = write_native(flakes, write_texture);
    if (!native_inputs) return Status::failure(native_inputs.error());

    // The shader's inputs that the pack decides, keyed by the shader's own
    // parameter names (osl/ecoat_coating.osl): the add-on copies them onto the
    // Script node as they are, and only makes the file names in
    // "shader_file_inputs" absolute. Unused atlas inputs repeat page 0.
    nlohmann::json inputs = nlohmann::json::object();
    for (int p = 0; p < kMaxAtlasPages; ++p)
        inputs["atlas" + std::to_string(p)] = page_names[p < pl.pages ? p : 0];
    inputs["cells"] = kCellsFile;
    inputs["corners"] = kCornersFile;
    inputs["pattern"] = kPatternFile;
    inputs["means"] = kMeansFile;
    inputs["means_width"] = mw;
    inputs["means_height"] = mh;
    inputs["atlas_gutter_x"] = gx;
    inputs["atlas_gutter_y"] = gy;
    inputs["atlas_mip"] = atlas->mip ? 1 : 0;
    inputs["slots_per_page"] = pl.slots_per_page;
    inputs["tile_width"] = tw;
    inputs["tile_height"] = th;
    inputs["atlas_columns"] = pl.columns;
    inputs["atlas_width"] = pl.columns * pw;
    inputs["atlas_height"] = pl.rows * ph;
    inputs["cells_width"] = cw;
    inputs["cells_height"] = ch;
    add_axis_inputs(inputs, "theta_h", g.theta_h);
    add_axis_inputs(inputs, "theta_d", g.theta_d);
    add_axis_inputs(inputs, "phi_d", g.phi_d);
    add_axis_inputs(inputs, "phi_h", g.phi_h);
    inputs["phi_d_fixed"] = g.phi_d.fixed_value;
    inputs["refraction_ior"] = d.header.plan.refraction_ior;
    inputs["btf"] = btf ? 1 : 0;
    inputs["specular"] = lobe.enabled ? 1 : 0;
    inputs["specular_k"] = lobe.k;
    inputs["specular_color"] = {lobe.color.r, lobe.color.g, lobe.color.b};
    inputs["specular_alpha"] = lobe.alpha;
    inputs["diffuse_albedo"] = {fit.diffuse.r, fit.diffuse.g, fit.diffuse.b};
    inputs["glossy_color"] = {fit.glossy.r, fit.glossy.g, fit.glossy.b};
    inputs["glossy_roughness"] = fit.glossy_roughness;
    inputs["coat_weight"] = fit.coat_weight;
    inputs["coat_ior"] = fit.coat_ior;
    inputs["coat_roughness"] = fit.coat_roughness;
    // Every input the shader's list gives the pack, and no other.
    const std::vector<std::string> owned = pack_input_names(false);
    for (const std::string& name : owned) {
        if (!inputs.contains(name))
            return Status::failure("pack: the shader input '" + name + "' was not written");
    }
    if (inputs.size() != owned.size())
        return Status::failure("pack: a shader input is not in osl/ecoat_inputs.h");
    const nlohmann::json file_inputs = pack_input_names(true);

    nlohmann::json j = {
        {"format_version", kPackFormatVersion},
        {"representation", representation_name(d.header.plan.representation)},
        {"slot_count", d.slot_count()},
        {"closure_fit_residual", fit.residual},
        {"tile_size_mm", d.header.tile_size_mm},
        {"max_elevation", d.header.plan.max_elevation},
        {"atlas_pages", page_names},
        {"cells", kCellsFile},
        {"source", d.header.source},
        {"source_dataset", source_path.empty() ? "" : fs::absolute(source_path).string()},
        {"shader_inputs", inputs},
        {"shader_file_inputs", file_inputs},
        {"native", *native_inputs},
        {"files", files},
    };
    const fs::path manifest = dir / kPackManifestFile;
    if (Status st = write_file_atomically(manifest.string(), j.dump(2) + "\n"); !st) return in_pack(st);
    if (Status st = move_pack_into_place(dir, target, out_dir); !st) return st;
    cleanup.keep = true;
    return {};
}

}  // namespace

namespace {

// The manifest is JSON, whose text is UTF-8: a path that is not is refused
// by name, before any work.
Status check_utf8(const std::string& path, const std::string& what)
{
    try {
        (void)nlohmann::json(path).dump();
    } catch (const nlohmann::json::exception&) {
        return Status::failure("cannot pack " + what + " '" + path +
                               "': the name is not valid UTF-8 (the manifest records it); rename it");
    }
    return {};
}

}  // namespace

Status pack_dataset(const Dataset& d, const std::string& out_dir, const std::string& source_path,
                    const LookupOptions& options, const PackOptions& pack)
{
    if (Status st = check_utf8(source_path, "the dataset"); !st) return st;
    if (Status st = check_utf8(out_dir, "into"); !st) return st;
    const size_t per_slot = size_t(d.header.tile_width) * d.header.tile_height * 3;
    auto load = [&](int first, int count, std::vector<float>& out) {
        out.assign(d.texels.begin() + long(first * per_slot),
                   d.texels.begin() + long((first + count) * per_slot));
        return Status{};
    };
    return pack_pages(d, load, out_dir, source_path, options, pack);
}

Status pack_dataset_file(const std::string& path, const std::string& out_dir, const LookupOptions& options,
                         const PackOptions& pack)
{
    if (Status st = check_utf8(path, "the dataset"); !st) return st;
    if (Status st = check_utf8(out_dir, "into"); !st) return st;
    auto reader = DatasetReader::open(path);
    if (!reader) return Status::failure(reader.error());
    auto load = [&](int first, int count, std::vector<float>& out) {
        return reader->read_slots(first, count, out);
    };
    return pack_pages(reader->layout(), load, out_dir, path, options, pack);
}

}  // namespace ecoat
