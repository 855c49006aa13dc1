#include "ecoat/dataset.h"

#include "core/atomic_image.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <new>
#include <sstream>
#include <thread>
#include <utility>

#include <unistd.h>

#include "core/exr_header.h"
#include "ecoat/atomic_file.h"
#include "ecoat/log.h"

namespace ecoat {

namespace fs = std::filesystem;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

namespace {

int columns_for(int slots)
{
    return std::max(1, static_cast<int>(std::ceil(std::sqrt(double(slots)))));
}

std::string bad(const std::string& path, const std::string& what)
{
    return "dataset '" + path + "': " + what;
}

}  // namespace

int Dataset::atlas_columns() const
{
    return columns_for(slot_count());
}

namespace {

// Header and plan of a dataset, without texels.
Result<Dataset> make_layout(const DatasetHeader& header)
{
    if (header.tile_width < 1 || header.tile_height < 1 || header.tile_width > 4096 ||
        header.tile_height > 4096)
        return Result<Dataset>::failure("tile size " + std::to_string(header.tile_width) + "x" +
                                        std::to_string(header.tile_height) + " px must lie in 1..4096");
    if (!(header.tile_size_mm > 0.0) || !std::isfinite(header.tile_size_mm))
        return Result<Dataset>::failure("tile size in mm must be positive");
    auto plan = make_sampling_plan(header.plan);
    if (!plan) return Result<Dataset>::failure(plan.error());
    Dataset d;
    d.header = header;
    d.plan = plan.take();
    return d;
}

}  // namespace

Result<Dataset> make_empty_dataset(const DatasetHeader& header)
{
    auto d = make_layout(header);
    if (!d) return d;
    const size_t values = size_t(d->slot_count()) * header.tile_width * header.tile_height * 3;
    try {
        d->texels.assign(values, 0.f);
    } catch (const std::bad_alloc&) {
        return Result<Dataset>::failure("out of memory for " + std::to_string(d->slot_count()) +
                                        " images of " + std::to_string(header.tile_width) + "x" +
                                        std::to_string(header.tile_height) + " px (" +
                                        std::to_string(values * sizeof(float) / 1000000) + " MB)");
    }
    return d;
}

Status fill_from_model(Dataset& d, const CoatingModel& model, int threads)
{
    const int slots = d.slot_count();
    if (threads <= 0) threads = std::max(1u, std::thread::hardware_concurrency());
    std::atomic<int> next{0}, done{0};
    Progress progress("sampling " + std::to_string(slots) + " images", slots);
    std::mutex progress_mutex;
    auto worker = [&] {
        for (int s; (s = next.fetch_add(1)) < slots;) {
            const Sample& smp = d.plan.samples[s];
            Vec3 wi = direction_deg(smp.theta_i, smp.phi_i);
            Vec3 wv = direction_deg(smp.theta_v, smp.phi_v);
            for (int y = 0; y < d.header.tile_height; ++y)
                for (int x = 0; x < d.header.tile_width; ++x) {
                    // What a camera pixel of the tile's pitch records.
                    Rgb c =
                        model.brdf_pixel((x + 0.5) / d.header.tile_width, (y + 0.5) / d.header.tile_height,
                                         1.0 / d.header.tile_width, wi, wv);
                    float* t = d.texel(s, x, y);
                    t[0] = c.r;
                    t[1] = c.g;
                    t[2] = c.b;
                }
            int n = done.fetch_add(1) + 1;
            std::lock_guard<std::mutex> lock(progress_mutex);
            progress.step(n);
        }
    };
    std::vector<std::jthread> pool;  // joined on unwind too: a failed start (EAGAIN) is no terminate()
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
    worker();
    for (auto& t : pool) t.join();
    return {};
}

Status write_dataset(const Dataset& d, const std::string& path)
{
    const int cols = d.atlas_columns();
    const int rows = (d.slot_count() + cols - 1) / cols;
    const int tw = d.header.tile_width, th = d.header.tile_height;
    ImageSpec spec(cols * tw, rows * th, 3, TypeDesc::HALF);
    spec.attribute("compression", "zip");
    spec.attribute("oiio:ColorSpace", "Linear");
    spec.attribute("ecoat:format_version", kDatasetFormatVersion);
    spec.attribute("ecoat:representation", std::string(representation_name(d.header.plan.representation)));
    spec.attribute("ecoat:step_theta_h", float(d.header.plan.step_theta_h));
    spec.attribute("ecoat:step_theta_d", float(d.header.plan.step_theta_d));
    spec.attribute("ecoat:step_phi_d", float(d.header.plan.step_phi_d));
    spec.attribute("ecoat:step_phi_h", float(d.header.plan.step_phi_h));
    spec.attribute("ecoat:max_elevation", float(d.header.plan.max_elevation));
    spec.attribute("ecoat:azimuth_separation", float(d.header.plan.azimuth_separation));
    spec.attribute("ecoat:phi_d", float(d.header.plan.phi_d));
    spec.attribute("ecoat:refraction_ior", float(d.header.plan.refraction_ior));
    spec.attribute("ecoat:slot_count", d.slot_count());
    spec.attribute("ecoat:tile_width", tw);
    spec.attribute("ecoat:tile_height", th);
    spec.attribute("ecoat:atlas_columns", cols);
    spec.attribute("ecoat:tile_size_mm", float(d.header.tile_size_mm));
    spec.attribute("ecoat:colorspace", kDatasetColorspace);
    spec.attribute("ecoat:quantity", kDatasetQuantity);
    spec.attribute("ecoat:units", kDatasetUnits);
    spec.attribute("ecoat:source", d.header.source);
    if (d.header.specular.enabled) {
        spec.attribute("ecoat:specular_k", float(d.header.specular.k));
        spec.attribute("ecoat:specular_color_r", d.header.specular.color.r);
        spec.attribute("ecoat:specular_color_g", d.header.specular.color.g);
        spec.attribute("ecoat:specular_color_b", d.header.specular.color.b);
        spec.attribute("ecoat:specular_alpha", float(d.header.specular.alpha));
    }

    // Assemble the atlas one row of tiles at a time.
    std::vector<float> scan(size_t(cols) * tw * th * 3);
    // Through an AtomicFile (atomic_image.h): the target is replaced only by
    // a whole file, and a full disk stops the write with its cause.
    auto file = AtomicFile::open(path);
    if (!file) return Status::failure(file.error());
    AtomicFileProxy proxy(*file);
    auto out = OIIO::ImageOutput::create("openexr");
    if (!out) return Status::failure("cannot write '" + path + "': OpenEXR output unavailable");
    if (!out->set_ioproxy(&proxy) || !out->open(path, spec))
        return Status::failure("cannot write '" + path + "': " + out->geterror());
    for (int r = 0; r < rows && !file->failed(); ++r) {
        std::fill(scan.begin(), scan.end(), 0.f);
        for (int c = 0; c < cols; ++c) {
            int s = r * cols + c;
            if (s >= d.slot_count()) break;
            for (int y = 0; y < th; ++y)
                std::copy_n(d.texel(s, 0, y), size_t(tw) * 3,
                            scan.data() + (size_t(y) * cols * tw + size_t(c) * tw) * 3);
        }
        if (!out->write_scanlines(r * th, (r + 1) * th, 0, TypeDesc::FLOAT, scan.data()))
            file->fail(out->geterror());
    }
    if (!out->close()) file->fail(out->geterror());
    return file->commit();
}

struct DatasetReader::Input {
    std::unique_ptr<OIIO::Filesystem::IOProxy> proxy;  // must outlive `image`
    std::unique_ptr<OIIO::ImageInput> image;
    ~Input()
    {
        if (image) image->close();
        image.reset();
    }
};

namespace {

// OpenImageIO's memory reader (2.4) reads before its buffer when a corrupt
// file's offsets send it to a negative position (the fuzzer found it: a
// heap-buffer-overflow in IOMemReader::pread). Reads outside the buffer get
// nothing here, as they would from a file.
class BoundedMemReader final : public OIIO::Filesystem::IOMemReader {
public:
    using IOMemReader::IOMemReader;
    size_t pread(void* buf, size_t size, int64_t offset) override
    {
        const auto length = int64_t(m_buf.size());
        if (offset < 0 || offset >= length) return 0;
        return IOMemReader::pread(buf, std::min<size_t>(size, size_t(length - offset)), offset);
    }
    size_t read(void* buf, size_t size) override
    {
        const size_t n = pread(buf, size, tell());
        seek(tell() + int64_t(n));
        return n;
    }
};

// OpenImageIO's OpenEXR reader and no other: `ImageInput::open` would try
// every format in turn on a file its OpenEXR reader refuses.
std::unique_ptr<OIIO::ImageInput> open_exr(const std::string& name, OIIO::Filesystem::IOProxy* proxy,
                                           std::string& error)
{
    auto in = OIIO::ImageInput::create("openexr");
    if (!in) {
        error = OIIO::geterror();
        return nullptr;
    }
    if (proxy && !in->set_ioproxy(proxy)) {
        error = in->geterror();
        return nullptr;
    }
    OIIO::ImageSpec spec;
    if (!in->open(name, spec)) {
        error = in->geterror();
        return nullptr;
    }
    return in;
}

}  // namespace

DatasetReader::DatasetReader() = default;
DatasetReader::DatasetReader(DatasetReader&&) noexcept = default;
DatasetReader& DatasetReader::operator=(DatasetReader&&) noexcept = default;
DatasetReader::~DatasetReader() = default;

Result<Dataset> read_dataset(const std::string& path)
{
    try {
        auto reader = DatasetReader::open(path);
        if (!reader) return Result<Dataset>::failure(reader.error());
        Dataset d = reader->layout();
        if (Status st = reader->read_slots(0, d.slot_count(), d.texels); !st)
            return Result<Dataset>::failure(st.error());
        return d;
    } catch (const std::bad_alloc&) {
        return Result<Dataset>::failure(bad(path, "out of memory while reading it"));
    }
}

namespace {

// No OpenEXR compression of real data comes near this ratio (deflate's limit
// is about 1032:1); a tiny file that claims more pixels is refused before
// anything is allocated for them.
constexpr double kMaxCompressionRatio = 10000.0;

// OpenEXR's magic number in a file's first four bytes.
bool exr_magic(const unsigned char head[4])
{
    return head[0] == 0x76 && head[1] == 0x2f && head[2] == 0x31 && head[3] == 0x01;
}

// `read(at, n, out)` over a file on disk, for exr_header_problem.
auto file_reader(std::ifstream& f)
{
    return [&f](std::uint64_t at, size_t n, void* out) {
        f.seekg(std::streamoff(at));
        return bool(f.read(static_cast<char*>(out), std::streamsize(n)));
    };
}

// OpenEXR allocates some header attributes at a size the file declares before
// it reads them: 8 KB declaring a 2 GB string (or a preview image of 2^32
// pixels) take that much memory. So the header is walked first, the way
// OpenEXR 3.1 reads it (fixed-size types by their own size, a channel list
// to its end, strings, string vectors and previews by their declared sizes),
// and a size beyond the end of the file is refused. `read(pos, n, out)` gives
// the file's bytes. A file without OpenEXR's magic number is refused here:
// no other image reader (libpng allocates a chunk at the size it declares,
// up to 2 GB) ever sees a dataset's bytes.
template <class Read>
std::string exr_header_problem(Read read, std::uint64_t size)
{
    unsigned char head[8];
    if (size < 8 || !read(0, 8, head) || !exr_magic(head))
        return "not an OpenEXR file (it does not begin with OpenEXR's magic number)";
    const bool multipart = head[5] & 0x10;
    const int max_name = (head[5] & 0x04) ? 255 : 31;  // the long-names flag
    std::uint64_t pos = 8;
    // A NUL-terminated name of at most `limit` bytes (OpenEXR reads no further).
    auto token = [&](std::string& out, int limit) {
        out.clear();
        char c;
        while (pos < size && read(pos++, 1, &c)) {
            if (c == '\0') return true;
            if (int(out.size()) >= limit) return false;
            out += c;
        }
        return false;
    };
    auto int32_at = [&](std::int64_t& v) {
        unsigned char b[4];
        if (pos + 4 > size || !read(pos, 4, b)) return false;
        pos += 4;
        v = std::int32_t(b[0] | b[1] << 8 | b[2] << 16 | std::uint32_t(b[3]) << 24);
        return true;
    };
    auto skip = [&](std::uint64_t n) {
        if (n > size - pos) return false;
        pos += n;
        return true;
    };
    static const std::pair<const char*, int> fixed[] = {
        {"int", 4},
        {"float", 4},
        {"double", 8},
        {"compression", 1},
        {"envmap", 1},
        {"lineOrder", 1},
        {"deepImageState", 1},
        {"tiledesc", 9},
        {"rational", 8},
        {"keycode", 28},
        {"timecode", 8},
        {"chromaticities", 32},
        {"box2i", 16},
        {"box2f", 16},
        {"v2i", 8},
        {"v2f", 8},
        {"v2d", 16},
        {"v3i", 12},
        {"v3f", 12},
        {"v3d", 24},
        {"m33f", 36},
        {"m33d", 72},
        {"m44f", 64},
        {"m44d", 128},
    };
    // What OpenEXR allocates at open: a buffer for a chunk of scanlines (or a
    // tile) of the data window's width, whatever the file holds.
    std::int64_t width = 0, height = 0;
    double pixel_bytes = 0.0, tile_area = 0.0;
    int compression = -1;
    for (int part = 0;; ++part) {
        std::string name, type;
        for (;;) {
            if (!token(name, max_name)) return "header is cut short or corrupt";
            if (name.empty()) break;  // the end of this header
            const std::string what = "header attribute " + name;
            if (!token(type, max_name) || type.empty()) return what + " is cut short or corrupt";
            std::int64_t bytes = 0;
            if (!int32_at(bytes) || bytes < 0) return what + " is cut short or corrupt";
            bool ok = true;
            int fixed_size = -1;
            for (const auto& [t, n] : fixed)
                if (type == t) fixed_size = n;
            if (fixed_size >= 0) {
                unsigned char v[16] = {};
                if ((name == "dataWindow" && type == "box2i") || (name == "tiles" && type == "tiledesc")) {
                    ok = pos + std::uint64_t(fixed_size) <= size && read(pos, size_t(fixed_size), v);
                    auto i32 = [&](int at) {
                        return std::int64_t(std::int32_t(v[at] | v[at + 1] << 8 | v[at + 2] << 16 |
                                                         std::uint32_t(v[at + 3]) << 24));
                    };
                    if (name == "dataWindow") {
                        width = i32(8) - i32(0) + 1;
                        height = i32(12) - i32(4) + 1;
                    } else {
                        tile_area = double(std::uint32_t(i32(0))) * double(std::uint32_t(i32(4)));
                    }
                }
                if (name == "compression" && type == "compression" && ok) {
                    unsigned char c = 0;
                    ok = pos < size && read(pos, 1, &c);
                    compression = c;
                }
                ok = ok && skip(std::uint64_t(fixed_size));
            } else if (type == "chlist") {
                std::string channel;
                while (ok && (ok = token(channel, 255)) && !channel.empty()) {
                    unsigned char t[4] = {};
                    ok = pos + 16 <= size && read(pos, 4, t) && skip(16);
                    // OpenEXR defines UINT 0, HALF 1 and FLOAT 2; OpenImageIO
                    // aborts the process on any other.
                    const std::uint32_t pixel_type =
                        t[0] | t[1] << 8 | t[2] << 16 | std::uint32_t(t[3]) << 24;
                    if (ok && pixel_type > 2)
                        return what + ": channel " + channel + " has pixel type " +
                               std::to_string(pixel_type) +
                               ", which OpenEXR does not define (0 uint, 1 half, 2 float): corrupt";
                    pixel_bytes += pixel_type == 1 ? 2 : 4;  // HALF; UINT and FLOAT are 4 bytes
                }
            } else if (type == "stringvector") {
                for (std::int64_t done = 0; ok && done < bytes;) {
                    std::int64_t n = 0;
                    ok = int32_at(n) && n >= 0 && skip(std::uint64_t(n));
                    done += 4 + n;
                }
            } else if (type == "preview") {
                std::int64_t w = 0, h = 0;
                ok = int32_at(w) && int32_at(h) &&
                     skip(std::uint64_t(std::uint32_t(w)) * std::uint32_t(h) * 4);
            } else if (type == "idmanifest") {
                return what + " is an ID manifest, which a dataset does not use";
            } else {
                ok = skip(std::uint64_t(bytes));  // string, floatvector and unknown types: as declared
            }
            if (!ok)
                return what + " (" + type + ", " + std::to_string(bytes) +
                       " bytes declared) runs past the end of the file: truncated or corrupt";
        }
        // A few kilobytes cannot hold gigapixels (see kMaxCompressionRatio).
        const double image_bytes = double(std::max<std::int64_t>(width, 0)) *
                                   double(std::max<std::int64_t>(height, 0)) * pixel_bytes;
        if (width <= 0 || height <= 0 || width > (1 << 30) || height > (1 << 30))
            return "data window of " + std::to_string(width) + " x " + std::to_string(height) +
                   " px is empty or absurd";
        if (image_bytes > kMaxCompressionRatio * double(size) ||
            tile_area * pixel_bytes > kMaxCompressionRatio * double(size)) {
            std::ostringstream m;
            m << "data window of " << width << " x " << height << " px (" << image_bytes / 1e9
              << " GB of pixels) in a file of " << size << " bytes: truncated or corrupt";
            return m.str();
        }
        if (!multipart) {
            // The chunk offset table follows the header: each chunk must start
            // after it and inside the file (OpenEXR 3.2 and later rebuild a
            // table that does not, so a file's acceptance would otherwise hang
            // on the library's version). Counted with the most scanlines a
            // chunk of this compression can hold (a tiled file: its first
            // tile), so that no valid table is read beyond its end.
            static const int kLinesPerChunk[] = {1, 1, 1, 16, 32, 16, 32, 32, 32, 256};
            const int lines = compression >= 0 && compression < 10 ? kLinesPerChunk[compression] : 256;
            const std::int64_t chunks =
                tile_area > 0.0 ? 1 : std::min<std::int64_t>((height + lines - 1) / lines, 1 << 20);
            const std::uint64_t table_end = pos + 8 * std::uint64_t(chunks);
            for (std::int64_t k = 0; k < chunks; ++k) {
                unsigned char b[8];
                if (table_end > size || !read(pos + 8 * std::uint64_t(k), 8, b))
                    return "chunk offset table runs past the end of the file: truncated";
                std::uint64_t offset = 0;
                for (int i = 7; i >= 0; --i) offset = offset << 8 | b[i];
                if (offset < table_end || offset >= size)
                    return "chunk " + std::to_string(k) + " is said to start at byte " +
                           std::to_string(offset) + ", outside the file's " + std::to_string(size) +
                           " bytes: truncated or corrupt";
            }
            break;
        }
        // Multi-part: headers follow one another until an empty one.
        char c;
        if (pos >= size || !read(pos, 1, &c)) return "header is cut short";
        if (c == '\0') break;
        if (part > 1000) return "more than 1000 parts";
    }
    return {};
}

}  // namespace

std::string exr_file_problem(const std::string& path)
{
    std::error_code ec;
    const std::uintmax_t size = fs::file_size(path, ec);
    if (ec) return {};  // the caller's reader names a missing or unreadable file
    std::ifstream f(path, std::ios::binary);
    auto read = file_reader(f);
    unsigned char head[4];
    if (size < 4 || !read(0, 4, head) || !exr_magic(head)) return {};
    return exr_header_problem(read, size);
}

Result<DatasetReader> DatasetReader::open(const std::string& path)
{
    using R = Result<DatasetReader>;
    std::error_code ec;
    const fs::file_status status = fs::status(path, ec);
    if (!fs::exists(status)) {
        if (auto preset = synth_preset(path))
            return R::failure(bad(path,
                                  "file not found; synth:NAME is a procedural model, evaluated where "
                                  "lookups are made: sample it into a file with `ecoat synth --preset " +
                                      *preset + "` first"));
        return R::failure(bad(path, "file not found"));
    }
    // A FIFO or a device (/dev/zero) would block or never end: refused before
    // anything opens it.
    if (!fs::is_regular_file(status))
        return R::failure(bad(path, std::string("is ") +
                                        (fs::is_directory(status) ? "a folder" : "not a regular file") +
                                        " (a FIFO, socket or device): a dataset is an OpenEXR file"));
    if (std::string why = input_file_problem(path); !why.empty()) return R::failure(bad(path, why));
    const std::uintmax_t size = fs::file_size(path, ec);
    if (ec) return R::failure(bad(path, "cannot read its size: " + ec.message()));
    {
        std::ifstream f(path, std::ios::binary);
        if (std::string problem = exr_header_problem(file_reader(f), size); !problem.empty())
            return R::failure(bad(path, problem));
    }
    auto input = std::make_unique<Input>();
    std::string error;
    try {
        input->image = open_exr(path, nullptr, error);
    } catch (const std::exception& e) {
        return R::failure(bad(path, std::string("not a readable OpenEXR image: ") + e.what()));
    }
    if (!input->image) return R::failure(bad(path, "not a readable OpenEXR image: " + error));
    return open_input(path, std::move(input), size);
}

Result<DatasetReader> DatasetReader::open_memory(const std::string& name, const void* data, size_t size)
{
    using R = Result<DatasetReader>;
    auto read = [&](std::uint64_t at, size_t n, void* out) {
        if (at > size || n > size - at) return false;
        std::memcpy(out, static_cast<const unsigned char*>(data) + at, n);
        return true;
    };
    if (std::string problem = exr_header_problem(read, size); !problem.empty())
        return R::failure(bad(name, problem));
    auto input = std::make_unique<Input>();
    input->proxy = std::make_unique<BoundedMemReader>(data, size);
    std::string error;
    try {
        input->image = open_exr(name, input->proxy.get(), error);
    } catch (const std::exception& e) {
        return R::failure(bad(name, std::string("not a readable OpenEXR image: ") + e.what()));
    }
    if (!input->image) return R::failure(bad(name, "not a readable OpenEXR image: " + error));
    return open_input(name, std::move(input), size);
}

namespace {

const char* type_words(TypeDesc t)
{
    if (t == TypeDesc::INT) return "an int";
    if (t == TypeDesc::FLOAT || t == TypeDesc::DOUBLE) return "a float";
    if (t == TypeDesc::STRING) return "a string";
    return nullptr;
}

// A plan's message starts with the PlanOptions fields at fault
// ("step_theta_h: ..."); in a file they are header attributes.
std::string as_header_problem(const std::string& plan_error, const PlanOptions& o)
{
    const std::pair<const char*, double> fields[] = {
        {"step_theta_h", o.step_theta_h},     {"step_theta_d", o.step_theta_d},
        {"step_phi_d", o.step_phi_d},         {"step_phi_h", o.step_phi_h},
        {"max_elevation", o.max_elevation},   {"phi_d", o.phi_d},
        {"refraction_ior", o.refraction_ior}, {"azimuth_separation", o.azimuth_separation},
    };
    const size_t colon = plan_error.find(": ");
    if (colon == std::string::npos) return plan_error;
    std::string named, rest = plan_error.substr(0, colon);
    int count = 0;
    while (!rest.empty()) {
        size_t comma = rest.find(", ");
        std::string field = rest.substr(0, comma);
        rest = comma == std::string::npos ? "" : rest.substr(comma + 2);
        bool known = false;
        for (const auto& [name, value] : fields)
            if (field == name) {
                std::ostringstream m;
                m << (count++ ? ", " : "") << "ecoat:" << name << " = " << value;
                named += m.str();
                known = true;
            }
        if (!known) return plan_error;
    }
    return std::string(count > 1 ? "header attributes " : "header attribute ") + named +
           plan_error.substr(colon);
}

// Floats read_slots reads in one call at most (16 MB), unless one row of
// tiles is larger.
constexpr size_t kBandValues = size_t(1) << 22;

// Half the machine's memory: what read_dataset may allocate for texels.
double memory_budget_bytes()
{
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
    if (pages <= 0 || page <= 0) return 8e9;
    return 0.5 * double(pages) * double(page);
}

std::string gigabytes(double bytes)
{
    std::ostringstream m;
    m.precision(3);
    m << bytes / 1e9 << " GB";
    return m.str();
}

// The header's attributes, each read by name and type. Every one is
// required: the names of all that are missing (and of those of the wrong
// type) are collected, so that one message lists them.
class HeaderAttributes {
public:
    explicit HeaderAttributes(const ImageSpec& spec) : spec_(spec) {}

    bool has(const char* name) const { return spec_.find_attribute(name) != nullptr; }
    void get_int(const char* name, int& v)
    {
        if (auto* p = find(name, TypeDesc::INT)) v = p->get_int();
    }
    void get_float(const char* name, double& v)
    {
        if (auto* p = find(name, TypeDesc::FLOAT)) v = p->get_float();
    }
    void get_string(const char* name, std::string& v)
    {
        if (auto* p = find(name, TypeDesc::STRING)) v = p->get_string();
    }
    bool any_missing() const { return !missing_.empty(); }
    bool any_wrong_type() const { return !wrong_type_.empty(); }
    /// "header lacks A, B; header attribute C is a string, expected an int".
    std::string faults() const
    {
        std::string m;
        if (!missing_.empty()) m = "header lacks " + missing_;
        if (!wrong_type_.empty())
            m += (m.empty() ? "header attribute " : "; header attribute ") + wrong_type_;
        return m;
    }

private:
    const OIIO::ParamValue* find(const char* name, TypeDesc type)
    {
        const OIIO::ParamValue* p = spec_.find_attribute(name);
        if (!p) {
            missing_ += (missing_.empty() ? "" : ", ") + std::string(name);
            return nullptr;
        }
        TypeDesc t = p->type();
        // A float may come as an int (oiiotool writes "5" as one) or a double.
        bool fits = t == type || (type == TypeDesc::FLOAT && (t == TypeDesc::INT || t == TypeDesc::DOUBLE));
        if (!fits) {
            const char* words = type_words(t);
            wrong_type_ += (wrong_type_.empty() ? "" : ", ") + std::string(name) + " is " +
                           (words ? words : "of type " + std::string(t.c_str())) + ", expected " +
                           type_words(type);
            return nullptr;
        }
        return p;
    }

    const ImageSpec& spec_;
    std::string missing_, wrong_type_;
};

// The header as stored, before it is checked against the image.
struct StoredHeader {
    DatasetHeader header;
    std::string representation, colorspace, quantity, units;
    int slots = 0, columns = 0;
    bool lobe = false;                     // a BTF's specular lobe is stored
    double specular_color[3] = {0, 0, 0};  // as stored, before the check
};

// Each step below returns what is wrong with the file (empty: nothing), in
// the words of its message after "dataset 'PATH': ".

// An OpenEXR image, flat.
std::string format_problem(const OIIO::ImageInput& in, const ImageSpec& spec)
{
    if (std::string(in.format_name()) != "openexr")
        return std::string("is a ") + in.format_name() + " image, not OpenEXR";
    if (spec.deep) return "is a deep OpenEXR image (many samples per pixel); a dataset is a flat RGB image";
    return "";
}

// ecoat's own, of the format version this build reads.
std::string version_problem(HeaderAttributes& attributes)
{
    int version = 0;
    attributes.get_int("ecoat:format_version", version);
    if (attributes.any_missing()) return "not an ecoat dataset (no ecoat:format_version)";
    if (attributes.any_wrong_type()) return attributes.faults();
    if (version != kDatasetFormatVersion)
        return "format version " + std::to_string(version) + " is not supported (this build reads version " +
               std::to_string(kDatasetFormatVersion) + ")";
    return "";
}

// Every attribute present and of its type.
std::string read_attributes(HeaderAttributes& a, StoredHeader& s)
{
    DatasetHeader& h = s.header;
    a.get_string("ecoat:representation", s.representation);
    a.get_float("ecoat:step_theta_h", h.plan.step_theta_h);
    a.get_float("ecoat:step_theta_d", h.plan.step_theta_d);
    a.get_float("ecoat:step_phi_d", h.plan.step_phi_d);
    a.get_float("ecoat:step_phi_h", h.plan.step_phi_h);
    a.get_float("ecoat:max_elevation", h.plan.max_elevation);
    a.get_float("ecoat:azimuth_separation", h.plan.azimuth_separation);
    a.get_int("ecoat:slot_count", s.slots);
    a.get_int("ecoat:tile_width", h.tile_width);
    a.get_int("ecoat:tile_height", h.tile_height);
    a.get_int("ecoat:atlas_columns", s.columns);
    a.get_float("ecoat:tile_size_mm", h.tile_size_mm);
    a.get_string("ecoat:colorspace", s.colorspace);
    a.get_string("ecoat:quantity", s.quantity);
    a.get_string("ecoat:units", s.units);
    a.get_string("ecoat:source", h.source);
    if (a.has("ecoat:phi_d")) a.get_float("ecoat:phi_d", h.plan.phi_d);
    if (a.has("ecoat:refraction_ior")) a.get_float("ecoat:refraction_ior", h.plan.refraction_ior);
    s.lobe = a.has("ecoat:specular_k");
    if (s.lobe) {
        a.get_float("ecoat:specular_k", h.specular.k);
        a.get_float("ecoat:specular_color_r", s.specular_color[0]);
        a.get_float("ecoat:specular_color_g", s.specular_color[1]);
        a.get_float("ecoat:specular_color_b", s.specular_color[2]);
        a.get_float("ecoat:specular_alpha", h.specular.alpha);
    }
    if (a.any_missing() || a.any_wrong_type()) return a.faults();
    return "";
}

// A stored specular lobe finite and non-negative: a NaN, infinite or negative
// one would look up to nan, inf or a negative BRDF, and reach the pack's
// manifest as null. Sets the header's lobe.
std::string specular_problem(StoredHeader& s)
{
    if (!s.lobe) return "";
    SpecularLobe& lobe = s.header.specular;
    const double* color = s.specular_color;
    std::string faults;
    auto check = [&](const char* name, double v, bool ok) {
        if (ok) return;
        std::ostringstream m;
        m << (faults.empty() ? "" : "; ") << "header attribute " << name << " = " << v;
        faults += m.str();
    };
    check("ecoat:specular_k", lobe.k, std::isfinite(lobe.k) && lobe.k >= 0.0);
    check("ecoat:specular_color_r", color[0], std::isfinite(color[0]) && color[0] >= 0.0);
    check("ecoat:specular_color_g", color[1], std::isfinite(color[1]) && color[1] >= 0.0);
    check("ecoat:specular_color_b", color[2], std::isfinite(color[2]) && color[2] >= 0.0);
    check("ecoat:specular_alpha", lobe.alpha,
          std::isfinite(lobe.alpha) && lobe.alpha > 0.0 && lobe.alpha <= 1e6);
    if (!faults.empty())
        return faults + ": the specular lobe needs finite k >= 0, colour >= 0 and alpha in (0, 1e6]";
    lobe.color = {float(color[0]), float(color[1]), float(color[2])};
    lobe.enabled = true;
    return "";
}

// A representation this build knows, BRDF in linear Rec.709. Sets the
// header's representation.
std::string quantity_problem(StoredHeader& s)
{
    auto r = parse_representation(s.representation);
    if (!r) return "header attribute ecoat:representation: " + r.error();
    s.header.plan.representation = *r;
    if (s.colorspace != kDatasetColorspace)
        return "colour space '" + s.colorspace + "' is not supported (expected " + kDatasetColorspace + ")";
    if (s.quantity != kDatasetQuantity || s.units != kDatasetUnits)
        return "stores '" + s.quantity + "' in '" + s.units + "', expected " + kDatasetQuantity + " in " +
               kDatasetUnits;
    return "";
}

// The pixels: R, G, B first (as OpenImageIO orders them), half or float, from (0, 0).
std::string channel_problem(const ImageSpec& spec)
{
    std::string names;
    for (int c = 0; c < spec.nchannels; ++c) names += (c ? ", " : "") + std::string(spec.channel_name(c));
    if (spec.nchannels < 3 || spec.channel_name(0) != "R" || spec.channel_name(1) != "G" ||
        spec.channel_name(2) != "B") {
        bool xyz = names.find('X') != std::string::npos && names.find('Z') != std::string::npos;
        return "has channels " + names + ", needs R, G, B (linear Rec.709)" +
               (xyz ? "; CIE XYZ data must be converted to RGB first" : "");
    }
    for (int c = 0; c < 3; ++c) {
        TypeDesc t = spec.channelformat(c);
        if (t != TypeDesc::HALF && t != TypeDesc::FLOAT)
            return "channel " + std::string(spec.channel_name(c)) + " stores " + t.c_str() +
                   " pixels; a dataset stores half or float BRDF values";
    }
    if (spec.x != 0 || spec.y != 0 || spec.z != 0 || spec.depth != 1)
        return "data window starts at (" + std::to_string(spec.x) + ", " + std::to_string(spec.y) +
               "), expected (0, 0)";
    return "";
}

// The grid's size, checked from the header alone before a plan is built or
// anything allocated (a tiny header can claim any size): against the image,
// the file's size and the memory budget.
std::string size_problem(const StoredHeader& s, const ImageSpec& spec, std::uintmax_t file_size)
{
    const DatasetHeader& h = s.header;
    const int slots = s.slots, cols = s.columns;
    if (h.tile_width < 1 || h.tile_height < 1 || h.tile_width > 4096 || h.tile_height > 4096)
        return "header attributes ecoat:tile_width x ecoat:tile_height = " + std::to_string(h.tile_width) +
               " x " + std::to_string(h.tile_height) + " px must lie in 1..4096";
    if (slots < 1 || slots > kMaxGridCells)
        return "header attribute ecoat:slot_count = " + std::to_string(slots) + " must lie in 1.." +
               std::to_string(kMaxGridCells);
    if (cols != columns_for(slots))
        return "header attribute ecoat:atlas_columns = " + std::to_string(cols) + ", expected " +
               std::to_string(columns_for(slots)) + " for " + std::to_string(slots) + " images";
    const long long rows = (slots + cols - 1) / cols;
    const long long want_w = (long long)cols * h.tile_width, want_h = rows * h.tile_height;
    if (spec.width != want_w || spec.height != want_h)
        return "image is " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
               " px, expected " + std::to_string(want_w) + "x" + std::to_string(want_h) + " for " +
               std::to_string(slots) + " tiles";
    const double stored = double(want_w) * double(want_h) * spec.nchannels * double(spec.channel_bytes());
    if (stored > kMaxCompressionRatio * double(file_size))
        return "header claims " + std::to_string(slots) + " tiles of " + std::to_string(h.tile_width) + "x" +
               std::to_string(h.tile_height) + " px (" + gigabytes(stored) + " of pixels) in a file of " +
               std::to_string(file_size) + " bytes: truncated or corrupt";
    const double texel_bytes = double(slots) * h.tile_width * h.tile_height * 3 * sizeof(float);
    if (texel_bytes > memory_budget_bytes())
        return std::to_string(slots) + " tiles of " + std::to_string(h.tile_width) + "x" +
               std::to_string(h.tile_height) + " px need " + gigabytes(texel_bytes) +
               " of memory, more than the " + gigabytes(memory_budget_bytes()) + " this machine allows";
    if (!(h.tile_size_mm > 0.0) || !std::isfinite(h.tile_size_mm))
        return "header attribute ecoat:tile_size_mm = " + std::to_string(h.tile_size_mm) +
               " must be a positive number of millimetres";
    return "";
}

// The plan rebuilt from the grid, capturing as many images as the header says.
std::string layout_problem(const StoredHeader& s, Dataset& d)
{
    auto made = make_layout(s.header);
    if (!made) return as_header_problem(made.error(), s.header.plan);
    d = made.take();
    if (s.slots != d.slot_count())
        return "header attribute ecoat:slot_count = " + std::to_string(s.slots) + " but its grid (" +
               s.representation + ") captures " + std::to_string(d.slot_count()) + " images";
    return "";
}

}  // namespace

Result<DatasetReader> DatasetReader::open_input(const std::string& path, std::unique_ptr<Input> input,
                                                std::uintmax_t file_size)
{
    using R = Result<DatasetReader>;
    try {
        const ImageSpec spec = input->image->spec();
        HeaderAttributes attributes(spec);
        StoredHeader stored;
        Dataset layout;
        // In this order: of a file with several faults, the first is named.
        std::string problem = format_problem(*input->image, spec);
        if (problem.empty()) problem = version_problem(attributes);
        if (problem.empty()) problem = read_attributes(attributes, stored);
        if (problem.empty()) problem = specular_problem(stored);
        if (problem.empty()) problem = quantity_problem(stored);
        if (problem.empty()) problem = channel_problem(spec);
        if (problem.empty()) problem = size_problem(stored, spec, file_size);
        if (problem.empty()) problem = layout_problem(stored, layout);
        if (!problem.empty()) return R::failure(bad(path, problem));

        DatasetReader reader;
        reader.path_ = path;
        reader.layout_ = std::move(layout);
        reader.input_ = std::move(input);
        return reader;
    } catch (const std::bad_alloc&) {
        return R::failure(bad(path, "out of memory while reading its header"));
    } catch (const std::exception& e) {
        return R::failure(bad(path, std::string("unreadable: ") + e.what()));
    }
}

Status DatasetReader::read_slots(int first, int count, std::vector<float>& out)
{
    const DatasetHeader& h = layout_.header;
    const int tw = h.tile_width, th = h.tile_height, cols = layout_.atlas_columns();
    const int width = cols * tw;
    if (first < 0 || count < 0 || first + count > layout_.slot_count())
        return Status::failure(bad(path_, "images " + std::to_string(first) + ".." +
                                              std::to_string(first + count) + " asked for, the file has " +
                                              std::to_string(layout_.slot_count())));
    try {
        out.assign(size_t(count) * tw * th * 3, 0.f);
    } catch (const std::bad_alloc&) {
        return Status::failure(bad(path_, "out of memory for " + std::to_string(count) + " images of " +
                                              std::to_string(tw) + "x" + std::to_string(th) + " px"));
    }
    if (count == 0) return {};
    // A band of rows of tiles at a time: the buffer holds at most a few rows'
    // worth of scanlines (or one row), not the image; each read_scanlines call
    // costs OpenEXR a set-up, so small tiles are read many rows together.
    const int row0 = first / cols, row1 = (first + count - 1) / cols;
    const size_t row_values = size_t(th) * width * 3;
    const int band_rows = int(std::clamp<size_t>(kBandValues / row_values, 1, size_t(row1 - row0 + 1)));
    std::vector<float> band;
    try {
        band.resize(row_values * band_rows);
    } catch (const std::bad_alloc&) {
        return Status::failure(bad(path_, "out of memory for a row of tiles"));
    }
    for (int band0 = row0; band0 <= row1; band0 += band_rows) {
        const int band1 = std::min(row1 + 1, band0 + band_rows);
        if (!input_->image->read_scanlines(0, 0, band0 * th, band1 * th, 0, 0, 3, TypeDesc::FLOAT,
                                           band.data()))
            return Status::failure(
                bad(path_, "pixel data unreadable (truncated or corrupt): " + input_->image->geterror()));
        int s_begin = std::max(first, band0 * cols), s_end = std::min(first + count, band1 * cols);
        for (int s = s_begin; s < s_end; ++s) {
            const int c = s % cols, r = s / cols - band0;
            for (int y = 0; y < th; ++y) {
                const float* src = band.data() + (size_t(r * th + y) * width + size_t(c) * tw) * 3;
                float* dst = out.data() + ((size_t(s - first) * th + y) * tw) * 3;
                for (int x = 0; x < tw * 3; ++x) {
                    float v = src[x];
                    if (!std::isfinite(v) || v < 0.f) {
                        std::ostringstream m;
                        m << "image " << s << " pixel (" << x / 3 << ", " << y << ") holds " << v
                          << "; BRDF values must be finite and non-negative";
                        return Status::failure(bad(path_, m.str()));
                    }
                    dst[x] = v;
                }
            }
        }
    }
    return {};
}

}  // namespace ecoat
