#include "ecoat/atomic_file.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <random>
#include <set>
#include <vector>

namespace ecoat {

namespace fs = std::filesystem;

namespace {

constexpr const char* kTempTag = ".ecoat-";

std::string errno_text(int e)
{
    return std::strerror(e);
}

// The characters of a temporary's random part and its check.
constexpr const char kAlphabet[] = "abcdefghijklmnopqrstuvwxyz0123456789";

// A random suffix: unique enough with the pid beside it, and retried on a clash.
std::string random_suffix()
{
    static std::atomic<unsigned> counter{0};
    std::random_device rd;
    std::mt19937_64 rng((std::uint64_t(rd()) << 32) ^ std::uint64_t(rd()) ^
                        std::uint64_t(std::chrono::steady_clock::now().time_since_epoch().count()) ^
                        (std::uint64_t(counter.fetch_add(1)) << 48));
    std::string s(4, 'x');
    for (char& c : s) c = kAlphabet[rng() % (sizeof kAlphabet - 1)];
    return s;
}

mode_t file_mode()
{
    const mode_t mask = ::umask(0);
    ::umask(mask);
    return mode_t(0666) & ~mask;
}

}  // namespace

namespace {

// The four characters that check a temporary's name: FNV-1a over the
// target's name, the pid and the random part, in base 36. A look-alike
// somebody typed fails it (1 in 36^4).
std::string name_check(const std::string& name, const std::string& pid, const std::string& random)
{
    std::uint64_t h = 1469598103934665603ull;
    for (const std::string* part : {&name, &pid, &random}) {
        for (unsigned char c : *part) h = (h ^ c) * 1099511628211ull;
        h = (h ^ 0xffu) * 1099511628211ull;
    }
    std::string out(4, 'x');
    for (char& c : out) {
        c = kAlphabet[h % 36];
        h /= 36;
    }
    return out;
}

// When the process `pid` started (seconds since the epoch), or -1 where it
// cannot be told (no /proc).
double process_start_time(long pid)
{
    std::FILE* f = std::fopen(("/proc/" + std::to_string(pid) + "/stat").c_str(), "r");
    if (!f) return -1.0;
    char buf[1024] = {};
    const size_t n = std::fread(buf, 1, sizeof buf - 1, f);
    std::fclose(f);
    const char* p = std::strrchr(buf, ')');  // the command's name may hold spaces
    if (n == 0 || !p) return -1.0;
    // Field 22 (starttime) is the 20th after the name's closing bracket.
    for (int field = 0; field < 20 && p; ++field) p = std::strchr(p + 1, ' ');
    if (!p) return -1.0;
    const double ticks = std::strtod(p + 1, nullptr);
    double boot = -1.0;
    if (std::FILE* st = std::fopen("/proc/stat", "r")) {
        char line[256];
        while (std::fgets(line, sizeof line, st))
            if (std::strncmp(line, "btime ", 6) == 0) boot = std::strtod(line + 6, nullptr);
        std::fclose(st);
    }
    const long hz = ::sysconf(_SC_CLK_TCK);
    return boot < 0 || hz <= 0 ? -1.0 : boot + ticks / double(hz);
}

}  // namespace

namespace {

// The target's name as its temporaries carry it: cut to 200 bytes (at a
// UTF-8 character's start) so that the temporary's own name, 25 bytes
// longer, stays within a file name's 255 (a legal 240-byte name was "File
// name too long"). outputs.py cuts the same.
std::string temporary_stem(const fs::path& target)
{
    std::string name = target.filename().string();
    if (name.empty() || name == "." || name == "..") return "out";
    constexpr size_t kStemBytes = 200;
    if (name.size() > kStemBytes) {
        size_t cut = kStemBytes;
        while (cut > 0 && (static_cast<unsigned char>(name[cut]) & 0xc0) == 0x80) --cut;
        name.resize(cut);
    }
    return name;
}

}  // namespace

std::string temporary_name_for(const std::string& target, long pid)
{
    const fs::path p(target);
    const std::string name = temporary_stem(p);
    const std::string id = std::to_string(pid < 0 ? long(::getpid()) : pid);
    const std::string random = random_suffix();
    return (p.parent_path() / ("." + name + kTempTag + id + "-" + random + name_check(name, id, random)))
        .string();
}

bool is_stale_temporary(const fs::path& path, const std::string& output_marker)
{
    // ".NAME.ecoat-PID-RRRRCCCC"
    const std::string file = path.filename().string();
    if (file.size() < 2 || file[0] != '.') return false;
    const size_t tag = file.rfind(kTempTag);
    if (tag == std::string::npos || tag < 2) return false;
    const std::string name = file.substr(1, tag - 1);
    const std::string rest = file.substr(tag + std::strlen(kTempTag));
    const size_t dash = rest.find('-');
    if (dash == std::string::npos || dash == 0 || rest.size() - dash - 1 != 8) return false;
    const std::string pid = rest.substr(0, dash), random = rest.substr(dash + 1, 4);
    if (pid.find_first_not_of("0123456789") != std::string::npos || pid.size() > 9) return false;
    if (rest.substr(dash + 5) != name_check(name, pid, random)) return false;
    // Made by this user, and a regular file or a folder with ecoat's marker.
    struct stat st {};
    if (::lstat(path.c_str(), &st) != 0 || st.st_uid != ::geteuid()) return false;
    double written = double(st.st_mtime);
    bool by_output_marker = false;
    if (S_ISDIR(st.st_mode)) {
        auto marked = [&](const std::string& file_name) {
            struct stat marker {};
            const fs::path m = path / file_name;
            if (file_name.empty() || ::lstat(m.c_str(), &marker) != 0 || !S_ISREG(marker.st_mode) ||
                marker.st_uid != ::geteuid())
                return false;
            written = double(marker.st_mtime);
            return true;
        };
        if (!marked(kStagingMarker)) {
            if (!marked(output_marker)) return false;
            by_output_marker = true;
        }
    } else if (!S_ISREG(st.st_mode)) {
        return false;
    }
    const long id = std::strtol(pid.c_str(), nullptr, 10);
    if (id == ::getpid()) return false;
    if (::kill(pid_t(id), 0) != 0 && errno == ESRCH) return true;
    if (by_output_marker) return false;  // its writer may be emptying it
    // The pid is taken: by the writer, or by a later process (a pid reused)
    // that started after the temporary was last written.
    const double started = process_start_time(id);
    return started > 0 && started > written + 2.0;
}

namespace {

std::mutex& registry_mutex()
{
    static std::mutex m;
    return m;
}

// The staging folders this process is building (make_temporary_folder), by
// absolute path: a file written inside one is made durable with the whole
// folder (one syncfs in place_folder), not one fsync of it and its folder
// each (simulate-capture writes 6,561 photos).
std::set<std::string>& staging()
{
    static std::set<std::string> s;
    return s;
}

std::string absolute_of(const fs::path& p)
{
    std::error_code ec;
    const fs::path a = fs::absolute(p, ec);
    return (ec ? p : a).lexically_normal().string();
}

bool in_staging_folder(const std::string& folder)
{
    std::lock_guard<std::mutex> lock(registry_mutex());
    if (staging().empty()) return false;
    for (fs::path p = absolute_of(folder); !p.empty(); p = p.parent_path()) {
        if (staging().count(p.string())) return true;
        if (p == p.parent_path()) break;
    }
    return false;
}

std::set<std::string>& registry()
{
    static std::set<std::string> r;
    return r;
}

// The outputs renamed into place so far (a file, or a folder placed whole):
// what a stop afterwards must not call "left as it was".
std::vector<std::string>& placed()
{
    static std::vector<std::string> p;
    return p;
}

// Set once the process is told to stop, before the signal thread waits for
// the registry's lock (so that a writer between two steps sees it at its next
// one): a temporary registered after that (a writer thread that was between
// making it and registering it) is removed at once.
std::atomic<bool>& stopping()
{
    static std::atomic<bool> s{false};
    return s;
}

void remove_path(const std::string& p)
{
    std::error_code ec;
    // Several passes: a writer thread may add a file while one runs, and a
    // pass ends at an entry another thread removed under it.
    for (int pass = 0; pass < 20 && fs::exists(fs::symlink_status(p, ec)); ++pass) fs::remove_all(p, ec);
}

}  // namespace

namespace {

// Runs `step` under the registry's lock unless the process is told to stop,
// so that a rename into place and the registry's record of it are one step to
// the signal thread: it sees both or neither. False where stopped.
template <class F>
bool unless_stopped(F&& step)
{
    std::lock_guard<std::mutex> lock(registry_mutex());
    if (stop_requested()) return false;
    step(registry());
    return true;
}

}  // namespace

void register_temporary(const fs::path& path)
{
    std::lock_guard<std::mutex> lock(registry_mutex());
    if (stopping())
        remove_path(path.string());
    else
        registry().insert(path.string());
}

void unregister_temporary(const fs::path& path)
{
    std::lock_guard<std::mutex> lock(registry_mutex());
    if (stopping()) return;  // the signal thread, waiting for the lock, removes what is still there
    registry().erase(path.string());
    staging().erase(absolute_of(path));
}

bool stop_requested()
{
    if (stopping()) return true;
    // A stop signal sent but not yet taken by the signal thread (the CLI
    // blocks them in every other thread): it is as good as taken.
    sigset_t pending;
    if (sigpending(&pending) != 0) return false;
    for (int sig : {SIGTERM, SIGINT, SIGHUP})
        if (sigismember(&pending, sig) == 1) return true;
    return false;
}

StopReport remove_registered_temporaries()
{
    stopping() = true;
    std::lock_guard<std::mutex> lock(registry_mutex());
    StopReport report{registry().size(), placed()};
    for (const auto& p : registry()) remove_path(p);
    registry().clear();
    return report;
}

std::string input_file_problem(const std::string& path)
{
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (fs::is_directory(st)) return "it is a folder";
    if (!fs::exists(st))
        return ec && ec != std::errc::no_such_file_or_directory ? ec.message() : "no such file";
    if (!fs::is_regular_file(st)) return "not a regular file";
    if (::access(path.c_str(), R_OK) != 0) return errno_text(errno);  // "Permission denied"
    return {};
}

void remove_stale_temporaries(const fs::path& target, const std::string& output_marker)
{
    const fs::path folder = target.parent_path().empty() ? fs::path(".") : target.parent_path();
    std::string prefix = ".";  // (not "." + string: GCC 12 warns falsely, -Wrestrict)
    prefix += temporary_stem(target);
    prefix += kTempTag;
    std::error_code ec;
    std::vector<fs::path> stale;
    for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string name = it->path().filename().string();
        if (name.rfind(prefix, 0) == 0 && is_stale_temporary(it->path(), output_marker))
            stale.push_back(it->path());
    }
    for (const auto& p : stale) fs::remove_all(p, ec);
}

Result<fs::path> make_temporary_folder(const fs::path& target, const std::string& output_marker)
{
    using R = Result<fs::path>;
    remove_stale_temporaries(target, output_marker);
    std::error_code ec;
    for (int attempt = 0; attempt < 16; ++attempt) {
        const fs::path dir = temporary_name_for(target.string());
        int e = 0;
        if (!unless_stopped([&](auto& reg) {
                if (::mkdir(dir.c_str(), 0777) == 0)
                    reg.insert(dir.string());  // removed if the process is told to stop
                else
                    e = errno;
            }))
            return R::failure("cannot create a folder beside '" + target.string() + "': stopped");
        if (e == 0) {
            // The marker: a small file, every step checked; the folder goes on failure.
            static const std::string_view text = "ecoat staging folder\n";
            const int fd =
                ::open((dir / kStagingMarker).c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
            int err = fd < 0 ? errno : 0;
            if (fd >= 0) {
                if (::write(fd, text.data(), text.size()) != ssize_t(text.size()))
                    err = errno ? errno : ENOSPC;
                if (::close(fd) != 0 && !err) err = errno;
            }
            if (!err) {
                std::lock_guard<std::mutex> lock(registry_mutex());
                staging().insert(absolute_of(dir));
                return dir;
            }
            unregister_temporary(dir);
            remove_path(dir.string());
            return R::failure("cannot write '" + target.string() + "': " + errno_text(err));
        }
        if (e != EEXIST)
            return R::failure("cannot create a folder beside '" + target.string() + "': " + errno_text(e));
    }
    return R::failure("cannot create a folder beside '" + target.string() + "': no free temporary name");
}

Status place_folder(const fs::path& built, const fs::path& target, const std::string& last,
                    const std::function<void(const fs::path&)>& remove_old, const std::string& first)
{
    std::error_code ec;
    const std::string failed = "cannot move the result into '" + target.string() + "': ";
    const std::string stopped = failed + "stopped";
    // Everything written inside the staging folder, durable at once (its
    // files skipped their own fsyncs); a late write error shows here.
    if (const int fd = ::open(built.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); fd >= 0) {
        const int synced = ::syncfs(fd);
        const int e = errno;
        ::close(fd);
        if (synced != 0) return Status::failure(failed + errno_text(e));
    }
    const fs::file_status st = fs::symlink_status(target, ec);
    if (!fs::exists(st)) {
        fs::remove(built / kStagingMarker, ec);
        int e = 0;
        if (!unless_stopped([&](auto& reg) {
                if (::renameat2(AT_FDCWD, built.c_str(), AT_FDCWD, target.c_str(), RENAME_NOREPLACE) != 0) {
                    e = errno;
                } else {
                    reg.erase(built.string());
                    placed().push_back(target.string());
                }
            }))
            return Status::failure(stopped);
        if (e) return Status::failure(failed + errno_text(e));
        return {};
    }
    if (fs::is_directory(st) && fs::is_empty(target, ec)) {
        // Each entry moved in is registered until the last is there: a stop
        // takes them all out again, as a failure does below.
        std::vector<fs::path> entries, moved;
        if (!first.empty() && fs::exists(built / first, ec)) entries.push_back(built / first);
        // The staging marker stays until the end: a SIGKILL meanwhile leaves
        // the rest in a folder the next run knows as a stale one of ecoat's.
        for (fs::directory_iterator it(built, ec), end; !ec && it != end; it.increment(ec)) {
            const fs::path name = it->path().filename();
            if (name != last && name != first && name != kStagingMarker) entries.push_back(it->path());
        }
        if (!last.empty() && fs::exists(built / last, ec)) entries.push_back(built / last);
        std::string why;
        for (const auto& e : entries) {
            const fs::path to = target / e.filename();
            int err = 0;
            if (!unless_stopped([&](auto& reg) {
                    if (::renameat2(AT_FDCWD, e.c_str(), AT_FDCWD, to.c_str(), RENAME_NOREPLACE) != 0)
                        err = errno;
                    else
                        reg.insert(to.string());
                })) {
                why = "stopped";
                break;
            }
            if (err) {
                why = errno_text(err);
                break;
            }
            moved.push_back(to);
        }
        if (!why.empty()) {
            for (const auto& m : moved) {  // removed first: registered until gone
                remove_path(m.string());
                unregister_temporary(m);
            }
            return Status::failure(failed + why);
        }
        {
            std::lock_guard<std::mutex> lock(registry_mutex());
            for (const auto& m : moved) registry().erase(m.string());
            placed().push_back(target.string());
        }
        fs::remove(built / kStagingMarker, ec);
        fs::remove(built, ec);
        return {};
    }
    // The staging marker goes out of the new folder before the exchange and
    // into the earlier one (now at `built`'s name) in the same step, which
    // stays registered until ecoat's files are taken out of it: stopped
    // before that, the signal thread removes it; killed, it is still known as
    // a stale one of ecoat's and the next run removes it.
    fs::remove(built / kStagingMarker, ec);
    int e = 0;
    if (!unless_stopped([&](auto& reg) {
            if (::renameat2(AT_FDCWD, built.c_str(), AT_FDCWD, target.c_str(), RENAME_EXCHANGE) != 0) {
                e = errno;
                return;
            }
            placed().push_back(target.string());
            reg.insert(built.string());  // now the earlier folder
            const int fd =
                ::open((built / kStagingMarker).c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
            if (fd >= 0) ::close(fd);
        }))
        return Status::failure(stopped);
    if (e) return Status::failure(failed + errno_text(e));
    // ecoat's files taken out of the earlier folder as one step to the
    // signal thread (it is short): a stop before it removes the folder whole,
    // one during it waits for it.
    unless_stopped([&](auto& reg) {
        remove_old(built);
        reg.erase(built.string());
        staging().erase(absolute_of(built));
        fs::remove(built / kStagingMarker, ec);
        fs::remove(built, ec);  // only if remove_old left it empty
    });
    return {};
}

namespace {

// Renames the whole temporary `named` over `target` unless the process is
// told to stop (then the signal thread removes `named`), and makes the
// rename durable (unless `durable` is false: inside a staging folder, which
// place_folder makes durable as a whole).
Status rename_into_place(const std::string& named, const std::string& target, bool durable)
{
    int e = 0;
    if (!unless_stopped([&](auto& reg) {
            if (::rename(named.c_str(), target.c_str()) != 0) {
                e = errno;
            } else {
                reg.erase(named);
                if (durable) placed().push_back(target);  // not a file inside a staging folder
            }
        }))
        return Status::failure("stopped");
    if (e) {
        std::error_code ec;
        if (fs::is_directory(target, ec)) return Status::failure("it is a folder");
        return Status::failure(errno_text(e));
    }
    if (!durable) return {};
    const fs::path folder =
        fs::path(target).parent_path().empty() ? fs::path(".") : fs::path(target).parent_path();
    const int dir = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dir >= 0) {
        ::fsync(dir);
        ::close(dir);
    }
    return {};
}

}  // namespace

struct AtomicFile::State {
    std::string target, folder, named;  // named: the temporary's name, if it has one
    int fd = -1;
    bool committed = false;
    std::string error;
    long long end = 0;

    ~State()
    {
        if (fd >= 0) ::close(fd);
        if (!committed && !named.empty()) {
            ::unlink(named.c_str());
            unregister_temporary(named);
        }
    }
};

AtomicFile::AtomicFile(std::unique_ptr<State> s) : s_(std::move(s)) {}
AtomicFile::AtomicFile(AtomicFile&& other) noexcept = default;
AtomicFile& AtomicFile::operator=(AtomicFile&& other) noexcept = default;
AtomicFile::~AtomicFile() = default;

Result<AtomicFile> AtomicFile::open(const std::string& target)
{
    using R = Result<AtomicFile>;
    auto s = std::make_unique<State>();
    s->target = target;
    const fs::path p(target);
    if (p.filename().empty() || p.filename() == "." || p.filename() == "..")
        return R::failure("cannot write '" + target + "': not a file name");
    s->folder = p.parent_path().empty() ? std::string(".") : p.parent_path().string();
    // What a killed writer of the same target left (not in a staging folder
    // of this process, which is new: listing it for each of its files made
    // simulate-capture quadratic in its photos).
    if (!in_staging_folder(s->folder)) remove_stale_temporaries(p);
    s->fd = ::open(s->folder.c_str(), O_TMPFILE | O_WRONLY | O_CLOEXEC, file_mode());
    if (s->fd < 0 && (errno == EOPNOTSUPP || errno == EISDIR || errno == EINVAL)) {
        // No unnamed files here: a unique name, removed on failure.
        for (int attempt = 0; attempt < 16 && s->fd < 0; ++attempt) {
            s->named = temporary_name_for(target);
            int e = 0;
            if (!unless_stopped([&](auto& reg) {
                    s->fd = ::open(s->named.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, file_mode());
                    if (s->fd >= 0)
                        reg.insert(s->named);  // removed if the process is told to stop
                    else
                        e = errno;
                })) {
                s->named.clear();
                return R::failure("cannot write '" + target + "': stopped");
            }
            errno = e;
            if (s->fd < 0 && e != EEXIST) break;
        }
        if (s->fd < 0) s->named.clear();
    }
    if (s->fd < 0) {
        const int e = errno;
        std::error_code ec;
        if (!fs::is_directory(s->folder, ec))
            return R::failure("cannot write '" + target + "': the folder '" + s->folder + "' does not exist");
        return R::failure("cannot write '" + target + "': " + errno_text(e));
    }
    return AtomicFile(std::move(s));
}

Status AtomicFile::pwrite(const void* data, size_t size, long long offset)
{
    if (!s_->error.empty()) return Status::failure(s_->error);
    const char* p = static_cast<const char*>(data);
    size_t done = 0;
    while (done < size) {
        const ssize_t n = ::pwrite(s_->fd, p + done, size - done, off_t(offset + (long long)done));
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            fail(n < 0 ? errno_text(errno) : "nothing written");
            return Status::failure(s_->error);
        }
        done += size_t(n);
    }
    s_->end = std::max(s_->end, offset + (long long)size);
    return {};
}

Status AtomicFile::write(std::string_view bytes)
{
    return pwrite(bytes.data(), bytes.size(), s_->end);
}

void AtomicFile::fail(const std::string& why)
{
    if (s_->error.empty()) s_->error = "cannot write '" + s_->target + "': " + why;
}

bool AtomicFile::failed() const
{
    return !s_->error.empty();
}
long long AtomicFile::size() const
{
    return s_->end;
}
const std::string& AtomicFile::target() const
{
    return s_->target;
}

Status AtomicFile::commit()
{
    State& s = *s_;
    if (!s.error.empty()) return Status::failure(s.error);
    if (s.committed) return Status::failure("cannot write '" + s.target + "': written twice");
    auto failed = [&](const std::string& why) {
        fail(why);
        return Status::failure(s.error);
    };
    const bool staged = in_staging_folder(s.folder);
    if (!staged && ::fsync(s.fd) != 0) return failed(errno_text(errno));
    if (s.named.empty()) {
        // Name the unnamed file, under a unique temporary name first: linkat
        // cannot replace the target.
        const std::string proc = "/proc/self/fd/" + std::to_string(s.fd);
        for (int attempt = 0; attempt < 16; ++attempt) {
            const std::string name = temporary_name_for(s.target);
            int e = 0;
            if (!unless_stopped([&](auto& reg) {
                    if (::linkat(AT_FDCWD, proc.c_str(), AT_FDCWD, name.c_str(), AT_SYMLINK_FOLLOW) == 0)
                        reg.insert(name);  // removed if the process is told to stop
                    else
                        e = errno;
                }))
                return failed("stopped");
            if (e == 0) {
                s.named = name;
                break;
            }
            if (e != EEXIST) return failed(errno_text(e));
        }
        if (s.named.empty()) return failed("no free temporary name");
    }
    const int fd = s.fd;
    s.fd = -1;
    if (::close(fd) != 0) return failed(errno_text(errno));
    if (CommitTogether* group = CommitTogether::active(s.target)) {
        // Whole and durable under its temporary name (still registered): the
        // group renames it, or removes it.
        group->ready(s.target, s.named);
        s.committed = true;
        return {};
    }
    if (Status st = rename_into_place(s.named, s.target, !staged); !st) return failed(st.error());
    s.committed = true;
    return {};
}

Status write_file_atomically(const std::string& target, std::string_view bytes)
{
    auto f = AtomicFile::open(target);
    if (!f) return Status::failure(f.error());
    if (Status st = f->write(bytes); !st) return st;
    return f->commit();
}

// ---- CommitTogether -----------------------------------------------------------

namespace {
thread_local CommitTogether* current_group = nullptr;
}

CommitTogether::CommitTogether(std::vector<std::string> targets)
    : targets_(std::move(targets)), ready_(targets_.size()), outer_(current_group)
{
    current_group = this;
}

CommitTogether::~CommitTogether()
{
    current_group = outer_;
    for (const std::string& named : ready_)
        if (!named.empty()) {
            ::unlink(named.c_str());
            unregister_temporary(named);
        }
}

CommitTogether* CommitTogether::active(const std::string& target)
{
    for (CommitTogether* g = current_group; g; g = g->outer_)
        if (std::find(g->targets_.begin(), g->targets_.end(), target) != g->targets_.end()) return g;
    return nullptr;
}

void CommitTogether::ready(const std::string& target, const std::string& named)
{
    const size_t k = size_t(std::find(targets_.begin(), targets_.end(), target) - targets_.begin());
    if (!ready_[k].empty()) {
        ::unlink(ready_[k].c_str());
        unregister_temporary(ready_[k]);
    }
    ready_[k] = named;
}

Status CommitTogether::commit()
{
    for (size_t k = 0; k < targets_.size(); ++k)
        if (ready_[k].empty()) return Status::failure("cannot write '" + targets_[k] + "': not written");
    for (size_t k = 0; k < targets_.size(); ++k) {
        if (Status st = rename_into_place(ready_[k], targets_[k], true); !st)
            return Status::failure("cannot write '" + targets_[k] + "': " + st.error());
        ready_[k].clear();
    }
    return {};
}

}  // namespace ecoat
