// ecoat/atomic_file.h — the one way ecoat writes a file: whole or not at all.
//
// An AtomicFile is an unnamed file in the target's folder (O_TMPFILE; where
// the file system has none, a unique temporary name beside the target, made
// as mkstemp makes it). Every write is checked; the first failure is kept and
// every later write dropped, so that a writer that cannot be told to stop
// (OpenEXR, below) runs to its end. commit() fsyncs the data, gives it a
// unique temporary name, renames it over the target and fsyncs the folder.
// Until then the target is untouched; on any failure, or if the process dies
// (SIGKILL included), nothing is left: an unnamed file vanishes with its
// descriptor. Messages name the target and the cause ("No space left on
// device", "File too large").
//
// The CLI ignores SIGXFSZ (main.cpp), so that a file-size limit is an error
// (EFBIG) the writer reports, not a death.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "ecoat/result.h"

namespace ecoat {

class AtomicFile {
public:
    /// A fresh temporary file for `target`, in its folder.
    static Result<AtomicFile> open(const std::string& target);

    AtomicFile(AtomicFile&& other) noexcept;
    AtomicFile& operator=(AtomicFile&& other) noexcept;
    AtomicFile(const AtomicFile&) = delete;
    AtomicFile& operator=(const AtomicFile&) = delete;
    ~AtomicFile();  ///< removes the temporary unless committed

    /// Appends `bytes`, every byte checked. After a failure nothing more is
    /// written and the failure is what commit() reports.
    Status write(std::string_view bytes);
    /// Writes at `offset` (for writers that seek), checked as write().
    Status pwrite(const void* data, size_t size, long long offset);
    /// Records a failure found elsewhere (e.g. a library's own error).
    void fail(const std::string& why);
    bool failed() const;
    /// Bytes written so far (the end of the furthest write).
    long long size() const;

    /// fsync, a unique name, rename over the target, fsync the folder.
    Status commit();

    const std::string& target() const;

private:
    struct State;
    explicit AtomicFile(std::unique_ptr<State> s);
    std::unique_ptr<State> s_;
};

/// Writes `bytes` as the whole of `target` (an AtomicFile).
Status write_file_atomically(const std::string& target, std::string_view bytes);

/// Files that replace their targets together or not at all (a world table
/// and its map). While a CommitTogether lives, an AtomicFile of this thread
/// whose target is one of `targets` commits only as far as a whole, durable
/// file under a unique temporary name beside its target; commit() then
/// renames each over its target, in the order given. Destroyed without
/// commit(), or after a failure, it removes the files not yet renamed.
class CommitTogether {
public:
    explicit CommitTogether(std::vector<std::string> targets);
    ~CommitTogether();
    CommitTogether(const CommitTogether&) = delete;
    CommitTogether& operator=(const CommitTogether&) = delete;
    /// Fails (naming the file) unless every target was written.
    Status commit();

private:
    friend class AtomicFile;
    static CommitTogether* active(const std::string& target);  ///< this thread's group holding `target`
    void ready(const std::string& target, const std::string& named);
    std::vector<std::string> targets_, ready_;  // ready_[k]: targets_[k]'s temporary, or empty
    CommitTogether* outer_;
};

/// A unique temporary name in `target`'s folder for something ecoat is about
/// to make there: ".NAME.ecoat-PID-RRRRCCCC", where CCCC checks NAME, PID and
/// RRRR (ecoat's own naming: a stranger's look-alike fails the check).
/// Nothing is created. `pid` is the maker's (this process by default).
std::string temporary_name_for(const std::string& target, long pid = -1);

/// True where `path` is a temporary ecoat made and may now remove: its name
/// is temporary_name_for's (the check holds), it belongs to this user, it is
/// a regular file, or a folder holding ecoat's staging marker
/// (make_temporary_folder), and the process that made it is gone (no such
/// pid, or one started after the temporary was last written: a pid reused).
/// A folder holding `output_marker` instead (the output's own marker, e.g. a
/// pack's manifest: an earlier output place_folder swapped out, its writer
/// killed before it could mark it) counts too, but only once no process has
/// the pid.
bool is_stale_temporary(const std::filesystem::path& path, const std::string& output_marker = {});

/// Removes `target`'s stale temporaries (is_stale_temporary) in its folder:
/// what an ecoat process killed while writing `target` (SIGKILL) left there.
/// Every AtomicFile::open and make_temporary_folder does this for its target.
void remove_stale_temporaries(const std::filesystem::path& target, const std::string& output_marker = {});

/// The staging marker's file name inside a make_temporary_folder folder
/// (the add-on's outputs.py knows it too).
inline constexpr const char* kStagingMarker = ".ecoat-staging";

/// A fresh folder, under a temporary name beside `target`, to build a folder
/// output in before place_folder moves it into place. It holds ecoat's
/// staging marker (so that, left by a killed process, it is recognised as
/// ecoat's and removed by the next one) and is registered
/// (register_temporary). Stale ones of the same target are removed first
/// (with `output_marker`: see is_stale_temporary).
Result<std::filesystem::path> make_temporary_folder(const std::filesystem::path& target,
                                                    const std::string& output_marker = {});

/// Why `path` cannot be read as an input file ("no such file", "it is a
/// folder", "not a regular file" for a FIFO or a device, which would block or
/// never end), or empty where it is a regular file (links followed).
std::string input_file_problem(const std::string& path);

/// Temporaries to remove if the process is told to stop (SIGTERM, SIGINT,
/// SIGHUP): the CLI's signal thread calls remove_registered_temporaries()
/// before it exits. A folder is removed with what it holds.
void register_temporary(const std::filesystem::path& path);
void unregister_temporary(const std::filesystem::path& path);
struct StopReport {
    size_t removed = 0;               ///< temporaries that were being written
    std::vector<std::string> placed;  ///< outputs already renamed into place, whole
};
StopReport remove_registered_temporaries();
/// Whether the process is stopping: remove_registered_temporaries() has run,
/// or a SIGTERM, SIGINT or SIGHUP is pending (blocked, not yet taken). Nothing
/// is renamed into place once it is.
bool stop_requested();

/// Moves the folder `built` (a temporary beside `target`) into place, whole or
/// not at all: renamed where nothing is; where `target` is an empty folder,
/// its entries are moved in one by one, `last` (a name in `built`, may be
/// empty) last, so that the folder given keeps its mode and owner, and each
/// entry moved in is registered until the last is there (a stop, or a
/// failure, takes them out again: the folder is left empty); else exchanged
/// with `target` atomically, `remove_old` then given the earlier folder (now
/// at `built`'s name, no longer registered) to remove what ecoat wrote there.
/// Once the process is told to stop, nothing is moved. The staging marker
/// (make_temporary_folder) is removed before anything is moved, or when
/// filling, after the last. `first` (a name in `built`, may
/// be empty) is moved in before the others: the output's own marker, so that
/// a folder left part filled by a SIGKILL, which nothing can take out again,
/// is still known as ecoat's and replaced by the next run.
Status place_folder(const std::filesystem::path& built, const std::filesystem::path& target,
                    const std::string& last,
                    const std::function<void(const std::filesystem::path&)>& remove_old,
                    const std::string& first = {});

}  // namespace ecoat
