#include "ecoat/pack.h"

#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "ecoat/closure_fit.h"
#include "ecoat/log.h"
#include "ecoat/native_fit.h"
#include "ecoat/text.h"
#include "pack/pack_pvt.h"

namespace ecoat {

namespace pack {

namespace {

// A pack, step by step (pack_pvt.h): the atlas, page by page, gathering the
// slots' means and the per-texel fit's sums as it goes; the tables; the
// closures and Native's textures fitted to what was gathered; the manifest,
// last. Everything is written into a fresh folder beside the target, moved
// into place at the end: a failure never leaves a half-written pack behind.
Status pack_pages(const Dataset& layout, const TileSource& load, const std::string& out_dir,
                  const std::string& source_path, const LookupOptions& options, const PackOptions& pack)
{
    const int tw = layout.header.tile_width, th = layout.header.tile_height, slots = layout.slot_count();
    auto atlas = atlas_layout(slots, tw, th, pack.page_size);
    if (!atlas) return Status::failure("cannot pack into '" + out_dir + "': " + atlas.error());
    if (!atlas->why_not.empty())
        log_warning("packing " + out_dir + " without MIP-filtered lookups: " + atlas->why_not +
                    "; a distant tile still blends into its mean, a near one is read at full resolution");
    PackFolder folder(out_dir);
    if (Status st = folder.open(); !st) return st;

    log_info("packing " + std::to_string(slots) + " images into " + std::to_string(atlas->pages.pages) +
             " page(s) in " + out_dir);
    const SpecularLobe lobe = options.resolve(layout.header);
    SlotMeans means(slots, tw, th);
    NativeAccumulator native(layout.plan, tw, th, lobe);
    std::vector<Rgb> lows(static_cast<size_t>(slots));
    const size_t texels = size_t(tw) * th;
    auto gather = [&](int slot, const float* tile) {
        means.add(slot, tile);
        lows[size_t(slot)] = lower_envelope(tile, texels);
        native.add(slot, tile, lows[size_t(slot)]);
    };
    double paging = 0, tabling = 0, closures = 0, flaking = 0, waiting = 0, nativing = 0, finishing = 0;
    Result<std::vector<std::string>> pages = Result<std::vector<std::string>>::failure("no pages written");
    timed(paging, [&] { pages = write_atlas(*atlas, slots, load, gather, folder); });
    if (!pages) return Status::failure(pages.error());

    // The tables are written on a thread of their own while the closures and
    // the flakes are fitted, which do not touch the folder.
    Status tables;
    Background tabler;
    tabler.start([&] { timed(tabling, [&] { tables = write_tables(layout, lobe, means, folder); }); });

    // Cycles' own closures fitted to each image's lower envelope: the
    // shader's emission adds what they miss (never negative where the data is
    // above the envelope), Native's flakes add it per texel.
    ClosureFit fit;
    timed(closures, [&] { fit = fit_base(layout, lows, options); });
    log_info(closure_fit_summary(fit));
    NativeFit flakes;
    timed(flaking, [&] { flakes = native.finish(fit, lows); });
    timed(waiting, [&] { tabler.wait(); });
    if (!tables) return tables;
    Result<nlohmann::json> native_inputs = Result<nlohmann::json>::failure("no Native textures written");
    timed(nativing, [&] { native_inputs = write_native(flakes, folder); });
    if (!native_inputs) return Status::failure(native_inputs.error());

    auto manifest =
        manifest_json({layout, *atlas, *pages, lobe, fit, *native_inputs, source_path}, folder.files());
    if (!manifest) return Status::failure(manifest.error());
    Status finished;
    timed(finishing, [&] { finished = folder.finish(*manifest); });
    log_debug("packed: " + stage_times({{"the pages", paging},
                                        {"the tables (beside the fits)", tabling},
                                        {"the closure fit", closures},
                                        {"the per-texel fit", flaking},
                                        {"waiting for the tables", waiting},
                                        {"Native's textures", nativing},
                                        {"the manifest and the move into place", finishing}}));
    return finished;
}

}  // namespace

std::string stage_times(const std::vector<std::pair<std::string, double>>& stages)
{
    std::ostringstream m;
    m.setf(std::ios::fixed);
    m.precision(2);
    for (size_t k = 0; k < stages.size(); ++k)
        m << (k ? ", " : "") << stages[k].first << " " << stages[k].second << " s";
    return m.str();
}

}  // namespace pack

namespace {

// The manifest is JSON, whose text is UTF-8: a path that is not is refused
// by name, before any work.
Status check_utf8(const std::string& path, const std::string& what)
{
    if (const std::string shown = not_utf8(path); !shown.empty())
        return Status::failure("cannot pack " + what + " '" + shown +
                               "': the name is not valid UTF-8 (the manifest records it); rename it");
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
    return pack::pack_pages(d, load, out_dir, source_path, options, pack);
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
    return pack::pack_pages(reader->layout(), load, out_dir, path, options, pack);
}

}  // namespace ecoat
