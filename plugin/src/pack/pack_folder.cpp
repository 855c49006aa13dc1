// The pack's output folder (pack_pvt.h): `--out` may name nothing yet, an
// empty folder or an earlier ecoat pack; a pack is replaced by rename from a
// fresh folder beside it, and nothing that ecoat did not write is ever
// deleted.
#include <OpenImageIO/hash.h>
#include <OpenImageIO/strutil.h>

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <vector>

#include "core/texture_file.h"
#include "ecoat/atomic_file.h"
#include "ecoat/pack.h"
#include "ecoat/pack_manifest.h"
#include "pack/pack_pvt.h"

namespace ecoat::pack {

namespace fs = std::filesystem;

namespace {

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
// the names its "files" lists (and the manifest) that are ecoat's own file
// names are ecoat's, nothing else; where the manifest does not parse (a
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
        // A name the manifest lists is ecoat's only if it is also one ecoat
        // writes: the manifest is data, and may have been edited to list a
        // user's file.
        const bool ours = is_pack_file_name(name) &&
                          (!parsed || std::find(listed.begin(), listed.end(), name) != listed.end());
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
    if (foreign) std::erase(*foreign, std::string(kStagingMarker));  // place_folder's, in the earlier pack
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

// A fresh staging folder beside the target (make_temporary_folder: ecoat's
// checked name and marker, so that the add-on and the next pack remove a
// killed pack's and never a stranger's), its parent made first.
Result<fs::path> make_partial_folder(const fs::path& target, const std::string& out_dir)
{
    std::error_code ec;
    const fs::path parent = target.parent_path();
    fs::create_directories(parent, ec);
    if (ec)
        return Result<fs::path>::failure("cannot create folder '" + parent.string() + "': " + ec.message());
    auto dir = make_temporary_folder(target, kPackManifestFile);
    if (!dir) return Result<fs::path>::failure("cannot pack into '" + out_dir + "': " + dir.error());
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

}  // namespace

PackFolder::~PackFolder()
{
    if (dir_.empty()) return;
    // Told to stop: the signal thread removes the folder (registered) whole;
    // two threads deleting one folder at once could leave it half there.
    if (!finished_ && !stop_requested()) {
        std::error_code ec;
        fs::remove(dir_ / kStagingMarker, ec);  // then only ecoat's files are left
        remove_pack_folder(dir_);
    }
    unregister_temporary(dir_);
}

Status PackFolder::open()
{
    auto checked = pack_target(out_dir_);
    if (!checked) return Status::failure(checked.error());
    target_ = *checked;
    auto partial = make_partial_folder(target_, out_dir_);
    if (!partial) return Status::failure(partial.error());
    dir_ = *partial;
    return {};
}

Status PackFolder::failed(const Status& failure) const
{
    std::string why = failure.error();
    for (size_t at; !dir_.empty() && (at = why.find(dir_.string())) != std::string::npos;)
        why.replace(at, dir_.string().size(), target_.string());
    return Status::failure("cannot pack into '" + out_dir_ + "': " + why);
}

Status PackFolder::write_texture(const OIIO::ImageBuf& image, const std::string& name, bool mipmap)
{
    if (Status st = make_tx(image, path(name), mipmap); !st) return failed(st);
    return record(name);
}

Status PackFolder::record(const std::string& name)
{
    auto record = file_record(path(name));
    if (!record) return failed(Status::failure(record.error()));
    files_[name] = *record;
    return {};
}

Status PackFolder::finish(const nlohmann::json& manifest)
{
    if (Status st = write_file_atomically(path(kPackManifestFile).string(), manifest.dump(2) + "\n"); !st)
        return failed(st);
    if (Status st = move_pack_into_place(dir_, target_, out_dir_); !st) return st;
    finished_ = true;
    return {};
}

}  // namespace ecoat::pack
