#include "outputs.h"

#include <OpenImageIO/imageio.h>

#include <sys/stat.h>

#include <filesystem>

#include "command.h"

namespace ecoat::cli {

namespace {

namespace fs = std::filesystem;

bool same_file(const struct stat& a, const struct stat& b)
{
    return a.st_dev == b.st_dev && a.st_ino == b.st_ino;
}

const char* marker_of(OutputKind kind)
{
    switch (kind) {
        case OutputKind::dataset:
            return "ecoat:format_version";
        case OutputKind::thumbnail:
            return "ecoat:thumbnail";
        case OutputKind::world_table:
            return "ecoat:world_table";
        case OutputKind::world_map:
            return "ecoat:world_map";
    }
    return "";
}

const char* name_of(OutputKind kind)
{
    switch (kind) {
        case OutputKind::dataset:
            return "an ecoat dataset";
        case OutputKind::thumbnail:
            return "an ecoat thumbnail";
        case OutputKind::world_table:
            return "an ecoat world table";
        case OutputKind::world_map:
            return "an ecoat world map";
    }
    return "";
}

// True where the regular file `path` carries `kind`'s marker. Only regular
// files are opened: a FIFO would block the read.
bool is_ours(const std::string& path, OutputKind kind)
{
    auto in = OIIO::ImageInput::open(path);
    if (!in) {
        OIIO::geterror();  // not an image: not ours; the message is not needed
        return false;
    }
    const OIIO::ParamValue* p = in->spec().find_attribute(marker_of(kind));
    in->close();
    return p != nullptr;
}

}  // namespace

int check_output_file(const std::string& option, const std::string& out,
                      const std::vector<std::string>& inputs, OutputKind kind, bool overwrite)
{
    struct stat o {};
    if (::stat(out.c_str(), &o) != 0) return 0;  // nothing there yet
    for (const std::string& in : inputs) {
        struct stat i {};
        if (in.empty() || in.rfind("synth:", 0) == 0 || ::stat(in.c_str(), &i) != 0) continue;
        if (same_file(o, i))
            return fail("option " + option + ": '" + out + "' is one of the inputs ('" + in +
                            "'); write to another file",
                        2);
    }
    if (S_ISDIR(o.st_mode)) return fail("cannot write '" + out + "': it is a folder");
    if (!S_ISREG(o.st_mode))  // a device, a FIFO, a socket: never replaced by a file, even when told
        return fail("cannot write '" + out + "': it is not a regular file (a device, a FIFO or a socket)");
    if (overwrite) return 0;
    if (!S_ISREG(o.st_mode) || !is_ours(out, kind))
        return fail("cannot write '" + out + "': it exists and is not " + std::string(name_of(kind)) +
                    "; give --overwrite to replace it");
    return 0;
}

int check_output_folder(const std::string& option, const std::string& out,
                        const std::vector<std::string>& inputs)
{
    std::error_code ec;
    const fs::path folder = fs::weakly_canonical(fs::absolute(out, ec), ec);
    if (ec) return 0;
    for (const std::string& in : inputs) {
        if (in.empty() || in.rfind("synth:", 0) == 0) continue;
        std::error_code iec;
        const fs::path file = fs::weakly_canonical(fs::absolute(in, iec), iec);
        if (iec) continue;
        auto [f, i] = std::mismatch(folder.begin(), folder.end(), file.begin(), file.end());
        if (f == folder.end())
            return fail("option " + option + ": the folder '" + out + "' holds the input '" + in +
                            "'; write to another folder",
                        2);
    }
    return 0;
}

}  // namespace ecoat::cli
