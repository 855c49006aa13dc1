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

/// A unique temporary name in `folder` for something ecoat is about to make
/// there (a folder built before it is renamed into place):
/// ".NAME.ecoat-PID-RANDOM". Nothing is created.
std::string temporary_name_for(const std::string& target);

/// True where `name` (a file name, no folder) is such a temporary name of
/// ecoat's whose process is gone: safe to remove.
bool is_stale_temporary(const std::string& name);

/// Why `path` cannot be read as an input file ("no such file", "it is a
/// folder", "not a regular file" for a FIFO or a device, which would block or
/// never end), or empty where it is a regular file (links followed).
std::string input_file_problem(const std::string& path);

/// Removes `target`'s temporaries left by ecoat processes that are gone
/// (SIGKILL), in its folder.
void remove_stale_temporaries(const std::filesystem::path& target);

/// Temporaries to remove if the process is told to stop (SIGTERM, SIGINT,
/// SIGHUP): the CLI's signal thread calls remove_registered_temporaries()
/// before it exits. A folder is removed with what it holds.
void register_temporary(const std::filesystem::path& path);
void unregister_temporary(const std::filesystem::path& path);
void remove_registered_temporaries();
/// Whether remove_registered_temporaries() has run: the process is stopping.
bool stop_requested();

/// Moves the folder `built` (a temporary beside `target`) into place:
/// renamed where nothing is; where `target` is an empty folder, its entries
/// are moved in one by one, `last` (a name in `built`, may be empty) last, so
/// that the folder given keeps its mode and owner; else exchanged with
/// `target` atomically, `remove_old` then given the earlier folder (now at
/// `built`'s name) to remove what ecoat wrote there.
Status place_folder(const std::filesystem::path& built, const std::filesystem::path& target,
                    const std::string& last,
                    const std::function<void(const std::filesystem::path&)>& remove_old);

}  // namespace ecoat
