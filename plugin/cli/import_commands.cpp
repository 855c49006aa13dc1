// import_commands.cpp — the acquisition commands: `import images|utia|merl`
// (photographs and public measured data to a dataset) and `simulate-capture`
// (the virtual gonioreflectometer that tests the importer).
//
// Plan and model options come from the groups the other commands share
// (options.h).
#include <OpenImageIO/strutil.h>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "command.h"
#include "ecoat/capture.h"
#include "ecoat/coating_model.h"
#include "ecoat/dataset.h"
#include "ecoat/log.h"
#include "options.h"
#include "outputs.h"

namespace ecoat::cli {

namespace {

namespace fs = std::filesystem;

// Blender's OCIO config shipped with bpy in the project's .venv, if any: the
// fallback after --ocio-config and $OCIO (ecoat::ColorOptions). The project
// is found from this executable (build/bin/ecoat): the first folder above it
// with .venv/lib/python3*/site-packages/bpy/*/datafiles/colormanagement/config.ocio.
std::string blender_ocio_config()
{
    std::error_code ec;
    fs::path dir = fs::read_symlink("/proc/self/exe", ec).parent_path();
    if (ec) return "";
    for (int up = 0; up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
        const fs::path lib = dir / ".venv" / "lib";
        if (!fs::is_directory(lib, ec)) continue;
        for (const auto& py : fs::directory_iterator(lib, ec)) {
            fs::path bpy = py.path() / "site-packages" / "bpy";
            if (!fs::is_directory(bpy, ec)) continue;
            for (const auto& version : fs::directory_iterator(bpy, ec)) {
                fs::path config = version.path() / "datafiles" / "colormanagement" / "config.ocio";
                if (fs::is_regular_file(config, ec)) return config.string();
            }
        }
    }
    return "";
}

struct ColorArgs {
    std::string color_space, config;
    void add_to(CLI::App* cmd, const std::string& default_text)
    {
        cmd->add_option(
            "--color-space", color_space,
            "colour space of the photos, a name in the OCIO config (default: " + default_text + ")");
        cmd->add_option("--ocio-config", config,
                        "OCIO config file (default: $OCIO, else Blender's from bpy, else the built-in one)");
    }
    ColorOptions options() const
    {
        ColorOptions c;
        c.color_space = color_space;
        c.config = config;
        c.fallback_config = blender_ocio_config();
        return c;
    }
};

Result<std::vector<double>> parse_numbers(const std::string& text, size_t count, const std::string& option)
{
    std::vector<double> v;
    std::string t = text;
    for (char& c : t)
        if (c == ',' || c == 'x' || c == 'X') c = ' ';
    std::istringstream in(t);
    double x;
    while (in >> x) v.push_back(x);
    if (!in.eof() || v.size() != count)
        return Result<std::vector<double>>::failure("option " + option + ": expected " +
                                                    std::to_string(count) + " numbers, got '" + text + "'");
    return v;
}

Status write_out(const Dataset& d, const std::string& out)
{
    if (Status st = write_dataset(d, out); !st) return st;
    log_info("wrote " + out + " (" + std::to_string(d.slot_count()) + " images of " +
             std::to_string(d.header.tile_width) + "x" + std::to_string(d.header.tile_height) + " px, " +
             std::string(representation_name(d.header.plan.representation)) + ")");
    return {};
}

class ImportImages final : public Command {
public:
    CLI::App* add_to(CLI::App& parent) override
    {
        auto* c = parent.add_subcommand("images", "captured photographs (a CSV or JSON table) to a dataset");
        c->add_option("table", table_,
                      "CSV or JSON: file, theta_i, phi_i, theta_v, phi_v [, exposure, corners]")
            ->required();
        c->add_option("--out", out_, "dataset file to write (.exr)")->required();
        c->add_flag("--overwrite", overwrite_, "replace --out even where it is not an ecoat dataset");
        plan_.add_to(c, false, " (default: inferred from the table's angles)");
        c->add_option("--tolerance", tolerance_,
                      "degrees between a photo's directions and its sample's (default 0.5)")
            ->check(CLI::Range(1e-6, 45.0));
        c->add_flag("--allow-missing", allow_missing_, "fill missing samples from the nearest photographed");
        color_.add_to(c, "the file's, else sRGB for 8/16-bit and linear Rec.709 for float");
        auto* crop = c->add_option("--crop", crop_, "the tile is this rectangle X,Y,W,H (px)");
        auto* corners =
            c->add_flag("--corners", corners_, "the tile's corners are the table's 'corners' column")
                ->excludes(crop);
        auto* markers =
            c->add_option("--markers", markers_, "auto: find the four fiducial markers in each photo")
                ->check(CLI::IsMember({"auto"}))
                ->excludes(crop)
                ->excludes(corners);
        // Without a rectification the import is refused: averaging the whole
        // photo (the board, the markers and the tile) must be asked for.
        c->add_flag("--whole-photo", whole_photo_,
                    "the whole photo is the tile (the photos are already rectified tiles); one of "
                    "--markers, --crop, --corners or this is needed")
            ->excludes(crop)
            ->excludes(corners)
            ->excludes(markers);
        c->add_option("--tile-size", tile_size_, "tile edge, px (default 64)")->check(CLI::Range(1, 4096));
        c->add_option("--tile-mm", tile_mm_, "tile edge on the sample, mm (default 5)")
            ->check(CLI::Range(1e-3, 1e4));
        auto* white =
            c->add_option("--white-reference", white_, "table of a white reference at the same geometry");
        c->add_option("--white-albedo", albedo_, "the white reference's albedo (default 0.99)")
            ->check(CLI::Range(1e-3, 1.0));
        c->add_option("--calibration", calibration_,
                      "BRDF = pixel / exposure x this, without a white reference")
            ->check(positive_number())
            ->excludes(white);
        c->add_option("--threads", threads_, "threads (0: all cores)")->check(CLI::Range(0, 4096));
        return c;
    }

    int run() override
    {
        // Never one of the inputs: the tables, and every photo they name.
        std::vector<std::string> inputs = {table_, white_};
        const std::pair<const std::string*, std::string> tables[] = {{&table_, ""},
                                                                     {&white_, "--white-reference: "}};
        for (const auto& [t, option] : tables) {
            if (t->empty()) continue;
            auto files = table_files(*t);
            if (!files) return fail(option + files.error());
            inputs.insert(inputs.end(), files->begin(), files->end());
        }
        if (int code = check_output_file("--out", out_, inputs, OutputKind::dataset, overwrite_)) return code;
        ImportImagesOptions o;
        o.table = table_;
        if (!plan_.representation.empty()) {
            auto p = plan_.options();
            if (!p) return fail(p);
            o.plan = *p;
        }
        o.tolerance_deg = tolerance_;
        o.allow_missing = allow_missing_;
        o.color = color_.options();
        if (!crop_.empty()) {
            auto v = parse_numbers(crop_, 4, "--crop");
            if (!v) return fail(v.error(), 2);
            if ((*v)[2] <= 0 || (*v)[3] <= 0)
                return fail("option --crop: width and height must be positive", 2);
            o.geometry.mode = TileGeometry::Mode::crop;
            o.geometry.crop = {(*v)[0], (*v)[1], (*v)[2], (*v)[3]};
        } else if (corners_) {
            o.geometry.mode = TileGeometry::Mode::corners;
        } else if (!markers_.empty()) {
            o.geometry.mode = TileGeometry::Mode::markers;
        } else if (whole_photo_) {
            o.geometry.mode = TileGeometry::Mode::whole;
        }
        o.tile_size = tile_size_;
        o.tile_mm = tile_mm_;
        o.white_reference = white_;
        o.white_albedo = albedo_;
        o.calibration = calibration_;
        o.threads = threads_;
        auto d = import_images(o);
        // The library names a bad option value as "option --NAME: ...": exit 2.
        if (!d) return fail(d.error(), d.invalid_argument() || d.error().rfind("option ", 0) == 0 ? 2 : 1);
        if (Status st = write_out(*d, out_); !st) return fail(st.error());
        return 0;
    }

private:
    std::string table_, out_, crop_, markers_, white_;
    PlanArgs plan_;
    ColorArgs color_;
    double tolerance_ = 0.5, tile_mm_ = 5.0, albedo_ = 0.99, calibration_ = 0.0;
    bool allow_missing_ = false, corners_ = false, whole_photo_ = false, overwrite_ = false;
    int tile_size_ = 64, threads_ = 0;
};

class ImportMerl final : public Command {
public:
    CLI::App* add_to(CLI::App& parent) override
    {
        auto* c = parent.add_subcommand("merl", "a MERL BRDF file (.binary) to an isotropic dataset");
        c->add_option("file", file_, "MERL .binary file")->required();
        c->add_option("--out", out_, "dataset file to write (.exr)")->required();
        c->add_flag("--overwrite", overwrite_, "replace --out even where it is not an ecoat dataset");
        plan_.add_to(c, false, " (isotropic or bivariate-isotropic; default bivariate-isotropic)");
        c->add_option("--tile-size", tile_size_, "edge of the uniform tile, px (default 1)")
            ->check(CLI::Range(1, 4096));
        c->add_option("--tile-mm", tile_mm_, "tile edge, mm (default 5)")->check(CLI::Range(1e-3, 1e4));
        return c;
    }
    int run() override
    {
        if (int code = check_output_file("--out", out_, {file_}, OutputKind::dataset, overwrite_))
            return code;
        auto p = plan_.options();
        if (!p) return fail(p);
        if (p->representation != Representation::isotropic &&
            p->representation != Representation::bivariate_isotropic)
            return fail("option --representation: MERL data are isotropic: isotropic or bivariate-isotropic",
                        2);
        auto d = import_merl(file_, *p, tile_size_, tile_mm_);
        if (!d) return fail(d.error());
        if (Status st = write_out(*d, out_); !st) return fail(st.error());
        return 0;
    }

private:
    std::string file_, out_;
    PlanArgs plan_;
    int tile_size_ = 1;
    double tile_mm_ = 5.0;
    bool overwrite_ = false;
};

class ImportUtia final : public Command {
public:
    CLI::App* add_to(CLI::App& parent) override
    {
        auto* c =
            parent.add_subcommand("utia", "a UTIA BTF folder (tl*_pl*_tv*_pv* images) to a BTF dataset");
        c->add_option("dir", dir_, "the folder (one subfolder per view, or all images in it)")->required();
        c->add_option("--out", out_, "dataset file to write (.exr)")->required();
        c->add_flag("--overwrite", overwrite_, "replace --out even where it is not an ecoat dataset");
        color_.add_to(c, "sRGB for PNG, CIE XYZ (D65) for EXR");
        c->add_option("--tolerance", tolerance_,
                      "degrees between a name's directions and the ring's (default 0.5)")
            ->check(CLI::Range(1e-6, 45.0));
        c->add_option("--tile-mm", tile_mm_, "tile edge on the sample, mm (default 10)")
            ->check(CLI::Range(1e-3, 1e4));
        c->add_option("--scale", scale_, "multiply every value (default 1)")->check(positive_number());
        c->add_option("--threads", threads_, "threads (0: all cores)")->check(CLI::Range(0, 4096));
        return c;
    }
    int run() override
    {
        std::vector<std::string> inputs;
        std::error_code ec;
        for (fs::recursive_directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec))
            inputs.push_back(it->path().string());
        if (int code = check_output_file("--out", out_, inputs, OutputKind::dataset, overwrite_)) return code;
        UtiaOptions o;
        o.color = color_.options();
        o.tolerance_deg = tolerance_;
        o.tile_mm = tile_mm_;
        o.scale = scale_;
        o.threads = threads_;
        auto d = import_utia(dir_, o);
        if (!d) return fail(d.error());
        if (Status st = write_out(*d, out_); !st) return fail(st.error());
        return 0;
    }

private:
    std::string dir_, out_;
    ColorArgs color_;
    double tolerance_ = 0.5, tile_mm_ = 10.0, scale_ = 1.0;
    int threads_ = 0;
    bool overwrite_ = false;
};

// `import` only groups its three sub-subcommands.
class Import final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* c = app.add_subcommand("import", "photographs or public measured data to a dataset");
        c->require_subcommand(1);
        for (auto& s : subs_) apps_.push_back(s->add_to(*c));
        return c;
    }
    int run() override
    {
        for (size_t k = 0; k < subs_.size(); ++k)
            if (*apps_[k]) return subs_[k]->run();
        return 2;
    }

private:
    std::vector<std::unique_ptr<Command>> subs_ = [] {
        std::vector<std::unique_ptr<Command>> v;
        v.push_back(std::make_unique<ImportImages>());
        v.push_back(std::make_unique<ImportUtia>());
        v.push_back(std::make_unique<ImportMerl>());
        return v;
    }();
    std::vector<CLI::App*> apps_;
};

class SimulateCapture final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* c = app.add_subcommand(
            "simulate-capture", "a virtual gonioreflectometer: photographs of a preset and captures.csv");
        c->add_option("--preset", preset_, OIIO::Strutil::join(coating_preset_names(), ", "))->required();
        model_.add_to(c);
        add_seed_option(c, seed_, "random seed of the model and the noise (default 1)");
        plan_.add_to(c, false, " (default bivariate-isotropic)");
        c->add_option("--camera", camera_, "camera size WxH, px (default 256x192)");
        c->add_option("--format", format_, "png or jpg (8-bit sRGB with noise) or exr (linear half float)")
            ->check(CLI::IsMember({"png", "jpg", "exr"}));
        c->add_option("--exposure-jitter", jitter_, "each shot up to this many stops darker (default 0)")
            ->check(CLI::Range(0.0, 10.0));
        c->add_option("--noise", noise_,
                      "noise, fraction of full scale (default 0.002 for png/jpg, 0 for exr)")
            ->check(CLI::Range(0.0, 1.0));
        c->add_option("--camera-distance", camera_mm_, "camera to sample, mm (default 1000)")
            ->check(positive_number());
        c->add_option("--light-distance", light_mm_, "point light to sample, mm (default 600)")
            ->check(positive_number());
        c->add_flag("--no-white-reference", no_white_, "do not photograph the white reference (white.csv)");
        c->add_option("--threads", threads_, "threads (0: all cores)")->check(CLI::Range(0, 4096));
        c->add_option("--out", out_, "folder for photos/, white/, captures.csv and white.csv")->required();
        c->add_flag("--overwrite", overwrite_, "replace --out even where it is not a simulated capture");
        return c;
    }
    int run() override
    {
        if (int code = check_output_folder("--out", out_, {model_.file})) return code;
        SimulateCaptureOptions o;
        o.overwrite = overwrite_;
        o.preset = preset_;
        o.seed = seed_;
        auto params = model_.parameters();
        if (!params) return fail(params);
        o.parameters = *params;
        auto p = plan_.options();
        if (!p) return fail(p);
        o.plan = *p;
        auto wh = parse_numbers(camera_, 2, "--camera");
        if (!wh) return fail(wh.error(), 2);
        o.camera_width = int((*wh)[0]);
        o.camera_height = int((*wh)[1]);
        o.format = format_ == "png"   ? SimulateCaptureOptions::Format::png
                   : format_ == "jpg" ? SimulateCaptureOptions::Format::jpg
                                      : SimulateCaptureOptions::Format::exr;
        o.exposure_jitter = jitter_;
        o.noise = noise_;
        o.camera_distance_mm = camera_mm_;
        o.light_distance_mm = light_mm_;
        o.white_reference = !no_white_;
        o.threads = threads_;
        o.color.fallback_config = blender_ocio_config();
        if (Status st = simulate_capture(o, out_); !st) return fail(st);
        log_info("wrote " + (fs::path(out_) / "captures.csv").string());
        return 0;
    }

private:
    std::string preset_, camera_ = "256x192", format_ = "exr", out_;
    ModelArgs model_;
    std::uint64_t seed_ = 1;
    PlanArgs plan_;
    double jitter_ = 0.0, noise_ = -1.0, camera_mm_ = 1000.0, light_mm_ = 600.0;
    bool no_white_ = false, overwrite_ = false;
    int threads_ = 0;
};

}  // namespace

void add_import_commands(Commands& out)
{
    out.push_back(std::make_unique<Import>());
    out.push_back(std::make_unique<SimulateCapture>());
}

}  // namespace ecoat::cli
