// The writer discipline's own rules (ecoat/atomic_file.h): which temporaries
// a later run may remove, and files committed together.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <utime.h>

#include <filesystem>
#include <fstream>
#include <set>

#include "ecoat/atomic_file.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace ecoat;

namespace {

// The pid of a process that has ended (and been reaped): no process has it.
long dead_pid()
{
    const pid_t child = ::fork();
    if (child == 0) ::_exit(0);
    int status = 0;
    ::waitpid(child, &status, 0);
    return long(child);
}

std::set<std::string> names_in(const fs::path& folder)
{
    std::set<std::string> out;
    for (const auto& e : fs::directory_iterator(folder)) out.insert(e.path().filename().string());
    return out;
}

void touch(const fs::path& p, const std::string& text = "x")
{
    std::ofstream(p) << text;
}

}  // namespace

TEST(AtomicFile, TheNextWriterRemovesOnlyEcoatsOwnStaleTemporaries)
{
    const fs::path dir = test::temp_dir("atomic_stale");
    const fs::path target = dir / "a.exr";
    const long gone = dead_pid();
    // Ecoat's: a file, and a staging folder with its marker, of a dead process.
    const fs::path file = temporary_name_for(target.string(), gone);
    touch(file);
    const fs::path folder = temporary_name_for(target.string(), gone);
    fs::create_directory(folder);
    touch(folder / ".ecoat-staging");
    touch(folder / "photo.png");
    // A pid reused: process 1 started long after this temporary was written.
    const fs::path reused = temporary_name_for(target.string(), 1);
    touch(reused);
    const struct utimbuf long_ago {
        1000, 1000
    };
    ASSERT_EQ(::utime(reused.c_str(), &long_ago), 0);
    // Not ecoat's, or not stale: all stay.
    std::string lookalike = fs::path(temporary_name_for(target.string(), gone)).filename().string();
    lookalike.back() = lookalike.back() == 'a' ? 'b' : 'a';  // the check no longer holds
    touch(dir / lookalike);
    const fs::path unmarked = temporary_name_for(target.string(), gone);  // a folder without the marker
    fs::create_directory(unmarked);
    touch(unmarked / "mine.txt");
    const fs::path link = temporary_name_for(target.string(), gone);  // a link, not a file
    fs::create_symlink(dir / lookalike, link);
    const fs::path alive = temporary_name_for(target.string(), long(::getppid()));  // its writer runs
    touch(alive);
    const fs::path other = temporary_name_for((dir / "b.exr").string(), gone);  // another target's
    touch(other);
    const fs::path strangers = dir / ".a.exr.ecoat-12-mine";
    touch(strangers);

    EXPECT_TRUE(is_stale_temporary(file));
    EXPECT_TRUE(is_stale_temporary(folder));
    EXPECT_TRUE(is_stale_temporary(reused));
    EXPECT_FALSE(is_stale_temporary(dir / lookalike));
    EXPECT_FALSE(is_stale_temporary(unmarked));
    EXPECT_FALSE(is_stale_temporary(link));
    EXPECT_FALSE(is_stale_temporary(alive));
    EXPECT_FALSE(is_stale_temporary(strangers));

    auto f = AtomicFile::open(target.string());  // the next writer of a.exr
    ASSERT_TRUE(f) << f.error();
    ASSERT_TRUE(f->write("new"));
    ASSERT_TRUE(f->commit());
    const std::set<std::string> expected = {"a.exr",
                                            lookalike,
                                            unmarked.filename().string(),
                                            link.filename().string(),
                                            alive.filename().string(),
                                            other.filename().string(),
                                            strangers.filename().string()};
    EXPECT_EQ(names_in(dir), expected);
    EXPECT_TRUE(fs::exists(unmarked / "mine.txt"));
}

TEST(AtomicFile, AStagingFolderCarriesTheMarkerUntilItIsPlaced)
{
    const fs::path dir = test::temp_dir("atomic_staging");
    const fs::path target = dir / "capture";
    auto made = make_temporary_folder(target);
    ASSERT_TRUE(made) << made.error();
    EXPECT_TRUE(fs::is_regular_file(*made / ".ecoat-staging"));
    touch(*made / "captures.csv", "table");
    fs::create_directory(target);  // an empty folder the user gave: filled
    ASSERT_TRUE(place_folder(*made, target, "captures.csv", [](const fs::path&) {}));
    unregister_temporary(*made);
    EXPECT_EQ(names_in(target), std::set<std::string>{"captures.csv"});
    EXPECT_EQ(names_in(dir), std::set<std::string>{"capture"});
}

TEST(AtomicFile, FilesCommittedTogetherReplaceTheirTargetsOnlyTogether)
{
    const fs::path dir = test::temp_dir("atomic_together");
    const std::string a = (dir / "table.exr").string(), b = (dir / "map.exr").string();
    touch(a, "old table");
    touch(b, "old map");
    auto contents = [](const std::string& p) {
        std::ifstream in(p);
        return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    };
    {  // never committed: both as they were, nothing left
        CommitTogether together({b, a});
        ASSERT_TRUE(write_file_atomically(a, "new table"));
        ASSERT_TRUE(write_file_atomically(b, "new map"));
        EXPECT_EQ(contents(a), "old table");
        EXPECT_EQ(names_in(dir).size(), 4u);  // the two whole temporaries wait
    }
    EXPECT_EQ(contents(a), "old table");
    EXPECT_EQ(contents(b), "old map");
    EXPECT_EQ(names_in(dir), (std::set<std::string>{"table.exr", "map.exr"}));
    {  // one not written: the commit fails naming it, nothing replaced
        CommitTogether together({b, a});
        ASSERT_TRUE(write_file_atomically(a, "new table"));
        const Status st = together.commit();
        ASSERT_FALSE(st);
        EXPECT_NE(st.error().find("map.exr"), std::string::npos) << st.error();
    }
    EXPECT_EQ(contents(a), "old table");
    EXPECT_EQ(names_in(dir), (std::set<std::string>{"table.exr", "map.exr"}));
    {
        CommitTogether together({b, a});
        ASSERT_TRUE(write_file_atomically(a, "new table"));
        ASSERT_TRUE(write_file_atomically(b, "new map"));
        ASSERT_TRUE(together.commit());
    }
    EXPECT_EQ(contents(a), "new table");
    EXPECT_EQ(contents(b), "new map");
    EXPECT_EQ(names_in(dir), (std::set<std::string>{"table.exr", "map.exr"}));
}
