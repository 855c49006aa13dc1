#include "ecoat/dataset.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <sstream>
#include <thread>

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
    if (d) d->texels.assign(size_t(d->slot_count()) * header.tile_width * header.tile_height * 3, 0.f);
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
    std::vector<std::thread> pool;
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
    fs::path target(path);
    std::string tmp_name = ".";  // (not "." + string: GCC 12 warns falsely, -Wrestrict)
    tmp_name += target.filename().string();
    tmp_name += ".partial.exr";
    fs::path tmp = target.parent_path() / tmp_name;
    auto out = OIIO::ImageOutput::create("openexr");
    if (!out) return Status::failure("cannot write '" + path + "': OpenEXR output unavailable");
    if (!out->open(tmp.string(), spec))
        return Status::failure("cannot write '" + path + "': " + out->geterror());
    for (int r = 0; r < rows; ++r) {
        std::fill(scan.begin(), scan.end(), 0.f);
        for (int c = 0; c < cols; ++c) {
            int s = r * cols + c;
            if (s >= d.slot_count()) break;
            for (int y = 0; y < th; ++y)
                std::copy_n(d.texel(s, 0, y), size_t(tw) * 3,
                            scan.data() + (size_t(y) * cols * tw + size_t(c) * tw) * 3);
        }
        if (!out->write_scanlines(r * th, (r + 1) * th, 0, TypeDesc::FLOAT, scan.data())) {
            std::string err = out->geterror();
            out->close();
            std::error_code ec;
            fs::remove(tmp, ec);
            return Status::failure("cannot write '" + path + "': " + err);
        }
    }
    if (!out->close()) {
        std::error_code ec;
        fs::remove(tmp, ec);
        return Status::failure("cannot write '" + path + "': " + out->geterror());
    }
    std::error_code ec;
    fs::rename(tmp, target, ec);
    if (ec) return Status::failure("cannot write '" + path + "': " + ec.message());
    return {};
}

struct DatasetReader::Input {
    std::unique_ptr<OIIO::ImageInput> image;
    ~Input()
    {
        if (image) image->close();
    }
};

DatasetReader::DatasetReader() = default;
DatasetReader::DatasetReader(DatasetReader&&) noexcept = default;
DatasetReader& DatasetReader::operator=(DatasetReader&&) noexcept = default;
DatasetReader::~DatasetReader() = default;

Result<Dataset> read_dataset(const std::string& path)
{
    auto reader = DatasetReader::open(path);
    if (!reader) return Result<Dataset>::failure(reader.error());
    Dataset d = reader->layout();
    if (Status st = reader->read_slots(0, d.slot_count(), d.texels); !st)
        return Result<Dataset>::failure(st.error());
    return d;
}

Result<DatasetReader> DatasetReader::open(const std::string& path)
{
    using R = Result<DatasetReader>;
    std::error_code ec;
    if (!fs::exists(path, ec)) {
        if (auto preset = synth_preset(path))
            return R::failure(bad(path,
                                  "file not found; synth:NAME is a procedural model, evaluated where "
                                  "lookups are made: sample it into a file with `ecoat synth --preset " +
                                      *preset + "` first"));
        return R::failure(bad(path, "file not found"));
    }
    auto in = OIIO::ImageInput::open(path);
    if (!in) return R::failure(bad(path, "not a readable OpenEXR image: " + OIIO::geterror()));
    const ImageSpec spec = in->spec();
    if (std::string(in->format_name()) != "openexr")
        return R::failure(bad(path, std::string("is a ") + in->format_name() + " image, not OpenEXR"));

    // Every header attribute is required; the names of all missing ones are
    // collected so that one message lists them.
    std::string missing;
    auto find = [&](const char* name, TypeDesc type) {
        const OIIO::ParamValue* p = spec.find_attribute(name, type);
        if (!p) missing += (missing.empty() ? "" : ", ") + std::string(name);
        return p;
    };
    auto get_int = [&](const char* name, int& v) {
        if (auto* p = find(name, TypeDesc::INT)) v = p->get_int();
    };
    auto get_float = [&](const char* name, double& v) {
        if (auto* p = find(name, TypeDesc::FLOAT)) v = p->get_float();
    };
    auto get_string = [&](const char* name, std::string& v) {
        if (auto* p = find(name, TypeDesc::STRING)) v = p->get_string();
    };

    int version = 0;
    get_int("ecoat:format_version", version);
    if (!missing.empty()) return R::failure(bad(path, "not an ecoat dataset (no ecoat:format_version)"));
    if (version != kDatasetFormatVersion)
        return R::failure(bad(path, "format version " + std::to_string(version) +
                                        " is not supported (this build reads version " +
                                        std::to_string(kDatasetFormatVersion) + ")"));

    DatasetHeader h;
    std::string rep, colorspace, quantity, units;
    int slots = 0, cols = 0;
    get_string("ecoat:representation", rep);
    get_float("ecoat:step_theta_h", h.plan.step_theta_h);
    get_float("ecoat:step_theta_d", h.plan.step_theta_d);
    get_float("ecoat:step_phi_d", h.plan.step_phi_d);
    get_float("ecoat:step_phi_h", h.plan.step_phi_h);
    get_float("ecoat:max_elevation", h.plan.max_elevation);
    get_float("ecoat:azimuth_separation", h.plan.azimuth_separation);
    get_int("ecoat:slot_count", slots);
    get_int("ecoat:tile_width", h.tile_width);
    get_int("ecoat:tile_height", h.tile_height);
    get_int("ecoat:atlas_columns", cols);
    get_float("ecoat:tile_size_mm", h.tile_size_mm);
    get_string("ecoat:colorspace", colorspace);
    get_string("ecoat:quantity", quantity);
    get_string("ecoat:units", units);
    get_string("ecoat:source", h.source);
    if (!missing.empty()) return R::failure(bad(path, "header lacks " + missing));
    if (spec.find_attribute("ecoat:phi_d", TypeDesc::FLOAT)) get_float("ecoat:phi_d", h.plan.phi_d);
    if (spec.find_attribute("ecoat:refraction_ior", TypeDesc::FLOAT))
        get_float("ecoat:refraction_ior", h.plan.refraction_ior);
    if (spec.find_attribute("ecoat:specular_k", TypeDesc::FLOAT)) {
        double r = 0, g = 0, b = 0;
        get_float("ecoat:specular_k", h.specular.k);
        get_float("ecoat:specular_color_r", r);
        get_float("ecoat:specular_color_g", g);
        get_float("ecoat:specular_color_b", b);
        get_float("ecoat:specular_alpha", h.specular.alpha);
        if (!missing.empty()) return R::failure(bad(path, "header lacks " + missing));
        h.specular.color = {float(r), float(g), float(b)};
        h.specular.enabled = true;
        if (!(h.specular.k >= 0.0) || !(h.specular.alpha > 0.0) || !std::isfinite(h.specular.k) ||
            !std::isfinite(h.specular.alpha))
            return R::failure(bad(path, "specular lobe needs k >= 0 and alpha > 0"));
    }

    auto r = parse_representation(rep);
    if (!r) return R::failure(bad(path, r.error()));
    h.plan.representation = *r;
    if (colorspace != kDatasetColorspace)
        return R::failure(bad(path, "colour space '" + colorspace + "' is not supported (expected " +
                                        kDatasetColorspace + ")"));
    if (quantity != kDatasetQuantity || units != kDatasetUnits)
        return R::failure(bad(path, "stores '" + quantity + "' in '" + units + "', expected " +
                                        kDatasetQuantity + " in " + kDatasetUnits));
    if (spec.nchannels < 3)
        return R::failure(bad(path, "has " + std::to_string(spec.nchannels) + " channels, needs RGB"));

    auto made = make_layout(h);
    if (!made) return R::failure(bad(path, made.error()));
    Dataset d = made.take();
    if (slots != d.slot_count())
        return R::failure(bad(path, "header says " + std::to_string(slots) + " images but its grid (" + rep +
                                        ") captures " + std::to_string(d.slot_count())));
    if (cols != d.atlas_columns())
        return R::failure(bad(path, "atlas has " + std::to_string(cols) + " columns, expected " +
                                        std::to_string(d.atlas_columns())));
    const int rows = (slots + cols - 1) / cols;
    if (spec.width != cols * h.tile_width || spec.height != rows * h.tile_height)
        return R::failure(
            bad(path, "image is " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
                          " px, expected " + std::to_string(cols * h.tile_width) + "x" +
                          std::to_string(rows * h.tile_height) + " for " + std::to_string(slots) + " tiles"));

    DatasetReader reader;
    reader.path_ = path;
    reader.layout_ = std::move(d);
    reader.input_ = std::make_unique<Input>();
    reader.input_->image = std::move(in);
    return reader;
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
    out.assign(size_t(count) * tw * th * 3, 0.f);
    if (count == 0) return {};
    // One row of tiles at a time: the buffer holds th scanlines, not the image.
    const int row0 = first / cols, row1 = (first + count - 1) / cols;
    std::vector<float> band(size_t(th) * width * 3);
    for (int row = row0; row <= row1; ++row) {
        if (!input_->image->read_scanlines(0, 0, row * th, (row + 1) * th, 0, 0, 3, TypeDesc::FLOAT,
                                           band.data()))
            return Status::failure(
                bad(path_, "pixel data unreadable (truncated or corrupt): " + input_->image->geterror()));
        int s_begin = std::max(first, row * cols), s_end = std::min(first + count, (row + 1) * cols);
        for (int s = s_begin; s < s_end; ++s) {
            int c = s % cols;
            for (int y = 0; y < th; ++y) {
                const float* src = band.data() + (size_t(y) * width + size_t(c) * tw) * 3;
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
