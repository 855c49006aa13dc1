// The `ecoat` command line: plan, synth, lookup, pack, fit-specular, thumbnail,
// lifetime, report.
// Failures become a message on standard error and a non-zero exit code:
// 1 for a failed operation (bad file, write error), 2 for a bad option.
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "command.h"
#include "ecoat/analysis.h"
#include "ecoat/dataset.h"
#include "ecoat/log.h"
#include "ecoat/lookup.h"
#include "ecoat/pack.h"
#include "ecoat/plan.h"
#include "ecoat/reference.h"

using namespace ecoat;

namespace {

struct PlanArgs {
    std::string representation = "bivariate-isotropic";
    double step_theta_h = -1, step_theta_d = -1, step_phi_d = -1, step_phi_h = -1;
    double max_elevation = 75.0, azimuth_separation = 0.0, phi_d = 90.0, refraction_ior = 0.0;

    void add_to(CLI::App* cmd, bool representation_required)
    {
        auto* r = cmd->add_option("--representation", representation,
                                  "btf, isotropic, bivariate-isotropic, anisotropic, bivariate-anisotropic");
        if (representation_required) r->required();
        cmd->add_option("--step-theta-h", step_theta_h, "theta_h step, degrees (paper: 5)");
        cmd->add_option("--step-theta-d", step_theta_d, "theta_d step, degrees (paper: 15; isotropic 5)");
        cmd->add_option("--step-phi-d", step_phi_d, "phi_d step, degrees (paper: 5)");
        cmd->add_option("--step-phi-h", step_phi_h, "phi_h step, degrees (paper: 15)");
        cmd->add_option("--max-elevation", max_elevation, "device's maximum elevation, degrees (paper: 75)");
        cmd->add_option("--phi-d", phi_d,
                        "phi_d the bivariate isotropic and anisotropic grids fix, degrees (paper: 90)");
        cmd->add_option("--refraction-ior", refraction_ior,
                        "put the grid inside a clear coat of this index (0: off, the paper's layout)");
        cmd->add_option("--azimuth-separation", azimuth_separation,
                        "bivariate anisotropic: azimuth between light and camera, degrees (0: coaxial)");
    }

    Result<PlanOptions> options() const
    {
        auto rep = parse_representation(representation);
        if (!rep) return Result<PlanOptions>::failure("option --representation: " + rep.error());
        PlanOptions o = PlanOptions::paper_defaults(*rep);
        if (step_theta_h >= 0) o.step_theta_h = step_theta_h;
        if (step_theta_d >= 0) o.step_theta_d = step_theta_d;
        if (step_phi_d >= 0) o.step_phi_d = step_phi_d;
        if (step_phi_h >= 0) o.step_phi_h = step_phi_h;
        o.max_elevation = max_elevation;
        o.azimuth_separation = azimuth_separation;
        o.phi_d = phi_d;
        o.refraction_ior = refraction_ior;
        return o;
    }
};

// Options of the BTF specular fix, shared by lookup and pack.
struct SpecularArgs {
    std::string fix = "auto", color;
    double k = -1, alpha = -1;

    void add_to(CLI::App* cmd)
    {
        cmd->add_option("--specular-fix", fix, "BTF: auto (as the file says), on, off")
            ->check(CLI::IsMember({"auto", "on", "off"}));
        cmd->add_option("--specular-k", k, "BTF: override the lobe's attenuation k");
        cmd->add_option("--specular-color", color, "BTF: override the lobe's colour c_s as R,G,B");
        cmd->add_option("--specular-alpha", alpha, "BTF: override the lobe's shininess alpha");
    }

    Result<LookupOptions> options() const
    {
        LookupOptions o;
        o.specular_fix = fix == "on"    ? LookupOptions::SpecularFix::on
                         : fix == "off" ? LookupOptions::SpecularFix::off
                                        : LookupOptions::SpecularFix::automatic;
        if (k >= 0) o.specular_k = k;
        if (alpha >= 0) {
            if (alpha == 0)
                return Result<LookupOptions>::failure("option --specular-alpha: must be positive");
            o.specular_alpha = alpha;
        }
        if (!color.empty()) {
            float r, g, b;
            char c1 = 0, c2 = 0;
            std::istringstream in(color);
            if (!(in >> r >> c1 >> g >> c2 >> b) || c1 != ',' || c2 != ',' || r < 0 || g < 0 || b < 0)
                return Result<LookupOptions>::failure("option --specular-color: expected R,G,B >= 0, got '" +
                                                      color + "'");
            o.specular_color = Rgb{r, g, b};
        }
        return o;
    }
};

// Overrides of a physical preset's parameters, shared by synth and lookup.
struct ModelArgs {
    std::vector<std::string> pairs;
    std::string file;

    void add_to(CLI::App* cmd)
    {
        cmd->add_option("--param", pairs, "override a preset parameter, KEY=VALUE (repeatable)");
        cmd->add_option("--params", file, "override preset parameters from a JSON object file");
    }

    Result<ModelParameters> parameters() const
    {
        ModelParameters out;
        if (!file.empty()) {
            auto read = read_model_parameters(file);
            if (!read) return Result<ModelParameters>::failure(read.error());
            out = *read;
        }
        for (const auto& kv : pairs) {
            auto eq = kv.find('=');
            if (eq == std::string::npos || eq == 0)
                return Result<ModelParameters>::failure("option --param: expected KEY=VALUE, got '" + kv +
                                                        "'");
            out[kv.substr(0, eq)] = kv.substr(eq + 1);
        }
        return out;
    }
};

// A camera's pixel pitch, as DPI or micrometres.
struct PitchArgs {
    double dpi = 0.0, pixel_um = 0.0;

    void add_to(CLI::App* cmd, const std::string& what)
    {
        auto* d =
            cmd->add_option("--dpi", dpi, "pixel pitch as dots per inch" + what)->check(CLI::Range(1.0, 1e6));
        cmd->add_option("--pixel-um", pixel_um, "pixel pitch in micrometres" + what)
            ->check(CLI::Range(0.01, 1e5))
            ->excludes(d);
    }
    bool given() const { return dpi > 0.0 || pixel_um > 0.0; }
    /// The pitch in millimetres, or `fallback` when neither option is given.
    double pitch_mm(double fallback) const
    {
        if (pixel_um > 0.0) return pixel_um / 1000.0;
        if (dpi > 0.0) return 25.4 / dpi;
        return fallback;
    }
};

using cli::fail;

int run_plan(const PlanArgs& args, const std::string& format)
{
    auto o = args.options();
    if (!o) return fail(o.error(), 2);
    auto plan = make_sampling_plan(*o);
    if (!plan) return fail(plan.error(), 2);
    if (format == "csv") {
        std::printf("theta_i,phi_i,theta_v,phi_v,theta_h,theta_d,phi_h,phi_d\n");
        for (const auto& s : plan->samples)
            std::printf("%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n", s.theta_i, s.phi_i, s.theta_v, s.phi_v,
                        s.theta_h, s.theta_d, s.phi_h, s.phi_d);
        return 0;
    }
    nlohmann::json samples = nlohmann::json::array();
    for (const auto& s : plan->samples)
        samples.push_back({{"theta_i", s.theta_i},
                           {"phi_i", s.phi_i},
                           {"theta_v", s.theta_v},
                           {"phi_v", s.phi_v},
                           {"theta_h", s.theta_h},
                           {"theta_d", s.theta_d},
                           {"phi_h", s.phi_h},
                           {"phi_d", s.phi_d}});
    nlohmann::json j = {{"representation", representation_name(o->representation)},
                        {"count", plan->samples.size()},
                        {"grid_count", plan->grid_count},
                        {"valid_count", plan->valid_count},
                        {"samples", samples}};
    std::cout << j.dump() << "\n";
    return 0;
}

int run_synth(const PlanArgs& args, const std::string& preset, int tile_size, std::uint64_t seed,
              const std::string& out, const ModelArgs& model_args, const PitchArgs& pitch)
{
    auto o = args.options();
    if (!o) return fail(o.error(), 2);
    auto params = model_args.parameters();
    if (!params) return fail(params.error(), 2);
    if (pitch.given()) {
        // The camera's pitch fixes the tile's physical size: tile px x pitch.
        if (params->count("tile_mm"))
            return fail("options --dpi/--pixel-um and --param tile_mm both set the tile's size; give one", 2);
        (*params)["tile_mm"] = std::to_string(tile_size * pitch.pitch_mm(0.0));
    }
    auto model = make_coating_model(preset, seed, *params);
    if (!model)
        return fail("option --preset: " + model.error() +
                        (pitch.given() ? " (--dpi and --pixel-um set the parameter tile_mm)" : ""),
                    2);
    DatasetHeader h;
    h.plan = *o;
    h.tile_width = h.tile_height = tile_size;
    h.tile_size_mm = (*model)->tile_size_mm();
    h.source = "synth:" + preset + " seed=" + std::to_string(seed);
    auto d = make_empty_dataset(h);
    if (!d) return fail(d.error(), 2);
    if (Status st = fill_from_model(*d, **model); !st) return fail(st.error());
    if (o->representation == Representation::btf) {
        // The specular fix's lobe, fitted against the model itself.
        d->header.specular = fit_btf_specular(*d, model->get());
        log_info("specular lobe fitted: k " + std::to_string(d->header.specular.k) + ", alpha " +
                 std::to_string(d->header.specular.alpha));
    }
    if (Status st = write_dataset(*d, out); !st) return fail(st.error());
    log_info("wrote " + out + " (" + std::to_string(d->slot_count()) + " images of " +
             std::to_string(tile_size) + "x" + std::to_string(tile_size) + " px)");
    return 0;
}

Result<std::pair<double, double>> parse_pair(const std::string& text, const std::string& option)
{
    double a = 0, b = 0;
    char comma = 0, extra = 0;
    std::istringstream in(text);
    if (!(in >> a >> comma >> b) || comma != ',' || (in >> extra))
        return Result<std::pair<double, double>>::failure("option " + option +
                                                          ": expected two numbers 'A,B', got '" + text + "'");
    if (!std::isfinite(a) || !std::isfinite(b))
        return Result<std::pair<double, double>>::failure("option " + option + ": values must be finite");
    return std::make_pair(a, b);
}

int run_lookup(const std::string& dataset, const std::string& wi, const std::string& wv,
               const std::string& uv, std::uint64_t seed, int threads, const SpecularArgs& specular,
               const ModelArgs& model_args, int synth_pixels, bool binary)
{
    auto options = specular.options();
    if (!options) return fail(options.error(), 2);
    auto params = model_args.parameters();
    if (!params) return fail(params.error(), 2);
    options->model_parameters = *params;
    options->model_pixel = synth_pixels > 0 ? 1.0 / synth_pixels : 0.0;
    auto ev = open_evaluator(dataset, seed, *options);
    if (!ev) return fail(ev.error());
    if (!wi.empty()) {
        auto i = parse_pair(wi, "--wi");
        auto v = parse_pair(wv, "--wv");
        auto t = parse_pair(uv.empty() ? "0.5,0.5" : uv, "--uv");
        if (!i) return fail(i.error(), 2);
        if (!v) return fail(v.error(), 2);
        if (!t) return fail(t.error(), 2);
        LookupQuery q{direction_deg(i->first, i->second), direction_deg(v->first, v->second), t->first,
                      t->second};
        Rgb c = (*ev)->evaluate(q);
        std::printf("%.9g %.9g %.9g\n", c.r, c.g, c.b);
        return 0;
    }
    std::vector<LookupQuery> queries;
    if (binary) {
        // Six little-endian float64 per query in, three float32 per result out.
        static_assert(std::endian::native == std::endian::little,
                      "the binary lookup format is little-endian");
        std::vector<char> in((std::istreambuf_iterator<char>(std::cin)), std::istreambuf_iterator<char>());
        constexpr size_t kQueryBytes = 6 * sizeof(double);
        if (in.size() % kQueryBytes != 0)
            return fail("standard input: " + std::to_string(in.size()) + " bytes is not a whole number of " +
                            std::to_string(kQueryBytes) + "-byte queries (6 float64 each)",
                        2);
        queries.resize(in.size() / kQueryBytes);
        for (size_t k = 0; k < queries.size(); ++k) {
            double q[6];
            std::memcpy(q, in.data() + k * kQueryBytes, kQueryBytes);
            for (double x : q)
                if (!std::isfinite(x))
                    return fail(
                        "standard input: query " + std::to_string(k + 1) + " holds a non-finite value", 2);
            queries[k] = {direction_deg(q[0], q[1]), direction_deg(q[2], q[3]), q[4], q[5]};
        }
        std::vector<Rgb> results(queries.size());
        evaluate_batch(**ev, queries, results, threads);
        std::vector<float> out(results.size() * 3);
        for (size_t k = 0; k < results.size(); ++k) {
            out[k * 3] = results[k].r;
            out[k * 3 + 1] = results[k].g;
            out[k * 3 + 2] = results[k].b;
        }
        if (std::fwrite(out.data(), sizeof(float), out.size(), stdout) != out.size() ||
            std::fflush(stdout) != 0)
            return fail("standard output: write failed");
        return 0;
    }
    std::string line;
    long number = 0;
    while (std::getline(std::cin, line)) {
        ++number;
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        std::istringstream in(line);
        double ti, pi, tv, pv, u, v;
        std::string extra;
        if (!(in >> ti >> pi >> tv >> pv >> u >> v) || (in >> extra))
            return fail("standard input line " + std::to_string(number) +
                            ": expected 'theta_i phi_i theta_v phi_v u v', got '" + line + "'",
                        2);
        queries.push_back({direction_deg(ti, pi), direction_deg(tv, pv), u, v});
    }
    std::vector<Rgb> results(queries.size());
    evaluate_batch(**ev, queries, results, threads);
    std::string out;
    char buf[96];
    for (const Rgb& c : results) {
        std::snprintf(buf, sizeof buf, "%.9g %.9g %.9g\n", c.r, c.g, c.b);
        out += buf;
    }
    std::fwrite(out.data(), 1, out.size(), stdout);
    return 0;
}

int run_pack(const std::string& dataset, const std::string& out_dir, const SpecularArgs& specular,
             int page_size)
{
    auto options = specular.options();
    if (!options) return fail(options.error(), 2);
    PackOptions pack;
    pack.page_size = page_size;
    if (Status st = pack_dataset_file(dataset, out_dir, *options, pack); !st) return fail(st.error());
    log_info("packed " + dataset + " into " + out_dir);
    return 0;
}

int run_thumbnail(const std::string& dataset, const std::string& out, int size, std::uint64_t seed)
{
    auto ev = open_evaluator(dataset, seed);
    if (!ev) return fail(ev.error());
    Image img = render_sphere(**ev, size, Vec3{-0.5, 0.6, 1.0});
    if (Status st = write_preview_png(img, out); !st) return fail(st.error());
    return 0;
}

// The report is written by plugin/report/fidelity_report.py (numpy and
// matplotlib, in the project's .venv); this command runs it with this binary.
int run_report(const std::string& out, bool quick)
{
    namespace fs = std::filesystem;
    const fs::path source(ECOAT_SOURCE_DIR);
    const char* env_python = std::getenv("ECOAT_PYTHON");
    const fs::path python = env_python ? fs::path(env_python) : source / ".venv" / "bin" / "python";
    const fs::path script = source / "plugin" / "report" / "fidelity_report.py";
    std::error_code ec;
    if (!fs::exists(python, ec))
        return fail("report: Python with numpy and matplotlib not found at '" + python.string() +
                    "' (run ./run setup, or set ECOAT_PYTHON)");
    if (!fs::exists(script, ec)) return fail("report: script not found at '" + script.string() + "'");
    const fs::path self = fs::read_symlink("/proc/self/exe", ec);
    std::vector<std::string> args = {python.string(), script.string(), "--out", out,
                                     "--ecoat",       self.string()};
    if (quick) args.push_back("--quick");
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    std::fflush(stdout);
    execv(python.c_str(), argv.data());
    return fail("report: cannot run '" + python.string() + "'");
}

int run_fit_specular(const std::string& dataset, const std::string& against, std::uint64_t seed,
                     const std::string& out)
{
    auto d = read_dataset(dataset);
    if (!d) return fail(d.error());
    if (d->header.plan.representation != Representation::btf)
        return fail("dataset '" + dataset + "': the specular fix is for BTF datasets, this one is " +
                        std::string(representation_name(d->header.plan.representation)),
                    2);
    std::shared_ptr<const CoatingModel> truth;
    if (!against.empty()) {
        if (against.rfind("synth:", 0) != 0)
            return fail("option --against: expected synth:NAME, got '" + against + "'", 2);
        auto model = make_coating_model(against.substr(6), seed);
        if (!model) return fail("option --against: " + model.error(), 2);
        truth = *model;
    }
    d->header.specular = fit_btf_specular(*d, truth.get());
    const SpecularLobe& l = d->header.specular;
    std::printf("k %.6g c_s %.6g,%.6g,%.6g alpha %.6g\n", l.k, l.color.r, l.color.g, l.color.b, l.alpha);
    if (Status st = write_dataset(*d, out); !st) return fail(st.error());
    return 0;
}

// The paper's pixel-lifetime experiment (SPEC §6) on a model or a dataset,
// as JSON: the medians over the highest-contrast pixels and the top pixel's
// curve.
int run_lifetime(const std::string& spec, std::uint64_t seed, const ModelArgs& model_args,
                 const PitchArgs& pitch, int patch, double step, int top)
{
    auto params = model_args.parameters();
    if (!params) return fail(params.error(), 2);
    std::shared_ptr<const Evaluator> ev;
    double tile_mm = 0.0, pitch_mm = pitch.pitch_mm(25.4 / 350.0);  // default: the paper's 350 DPI
    if (spec.rfind("synth:", 0) == 0) {
        auto model = make_coating_model(spec.substr(6), seed, *params);
        if (!model) return fail("option --dataset: " + model.error(), 2);
        tile_mm = (*model)->tile_size_mm();
        ev = std::make_shared<ModelEvaluator>(*model, pitch_mm / tile_mm);
    } else {
        if (!params->empty()) return fail("option --param: model parameters are for synth:NAME only", 2);
        auto d = read_dataset(spec);
        if (!d) return fail(d.error());
        tile_mm = d->header.tile_size_mm;
        ev = std::make_shared<DatasetEvaluator>(std::make_shared<const Dataset>(std::move(*d)));
    }
    LifetimeSweep sweep = lifetime_sweep(*ev, pitch_mm / tile_mm, patch, step, top);
    nlohmann::ordered_json j = {{"dataset", spec},
                                {"pixel_um", pitch_mm * 1000.0},
                                {"patch_px", patch},
                                {"top", top},
                                {"median_lifetime_deg", sweep.median_lifetime_deg},
                                {"median_irregularity", sweep.median_irregularity},
                                {"peak",
                                 {{"at_deg", sweep.peak.at_deg},
                                  {"width_deg", sweep.peak.width_deg},
                                  {"irregularity", sweep.peak.irregularity}}},
                                {"light_deg", sweep.light_deg},
                                {"curve", sweep.curve}};
    std::cout << j.dump() << "\n";
    return 0;
}

}  // namespace

int main(int argc, char** argv)
{
    CLI::App app{"ecoat: measured effect coatings for Cycles"};
    app.require_subcommand(1);
    std::string log_level;
    app.add_option("--log-level", log_level, "debug, info, warning, error, quiet");

    PlanArgs plan_args;
    std::string format = "json";
    auto* plan = app.add_subcommand("plan", "print a sampling plan (capture recipe)");
    plan_args.add_to(plan, true);
    plan->add_option("--format", format, "json or csv")->check(CLI::IsMember({"json", "csv"}));

    PlanArgs synth_args;
    std::string preset, out;
    int tile_size = 64;
    std::uint64_t seed = 1;
    auto* synth = app.add_subcommand("synth", "sample a procedural coating into a dataset");
    synth->add_option("--preset", preset, "lambert, metallic, vmp, silverdollar, utp, polychromatic, pearl")
        ->required();
    ModelArgs synth_model;
    synth_model.add_to(synth);
    synth_args.add_to(synth, false);
    synth->add_option("--tile-size", tile_size, "tile edge in pixels (default 64)")
        ->check(CLI::Range(1, 4096));
    synth->add_option("--seed", seed, "random seed (default 1)");
    synth->add_option("--out", out, "dataset file to write (.exr)")->required();
    PitchArgs synth_pitch;
    synth_pitch.add_to(synth, " (sets the tile's size to tile px x pitch)");

    std::string dataset, wi, wv, uv;
    int threads = 0;
    std::uint64_t lookup_seed = 1;
    auto* lookup =
        app.add_subcommand("lookup", "interpolated BRDF (r g b, 1/sr); queries on stdin without --wi");
    lookup->add_option("--dataset", dataset, "dataset file, or synth:NAME for the exact model")->required();
    auto* wi_opt = lookup->add_option("--wi", wi, "light direction THETA,PHI (degrees)");
    lookup->add_option("--wv", wv, "camera direction THETA,PHI (degrees)")->needs(wi_opt);
    wi_opt->needs(lookup->get_option("--wv"));
    lookup->add_option("--uv", uv, "tile position U,V in [0,1), wrapping (default 0.5,0.5)");
    lookup->add_option("--seed", lookup_seed, "seed for synth:NAME (default 1)");
    lookup->add_option("--threads", threads, "threads for batch queries (0: all cores)");
    SpecularArgs lookup_specular;
    lookup_specular.add_to(lookup);
    ModelArgs lookup_model;
    lookup_model.add_to(lookup);
    bool lookup_binary = false;
    lookup
        ->add_flag(
            "--binary", lookup_binary,
            "stdin: 6 little-endian float64 per query (theta_i phi_i theta_v phi_v u v); stdout: 3 float32")
        ->excludes(wi_opt);
    int synth_pixels = 0;
    lookup
        ->add_option("--synth-pixels", synth_pixels,
                     "synth:NAME: average each query over a pixel of a tile this many px wide (0: a point)")
        ->check(CLI::Range(0, 4096));

    std::string pack_in, pack_out;
    auto* pack = app.add_subcommand("pack", "write the textures the OSL shader reads");
    pack->add_option("dataset", pack_in, "dataset file")->required();
    pack->add_option("--out", pack_out, "output folder")->required();
    SpecularArgs pack_specular;
    pack_specular.add_to(pack);
    int page_size = PackOptions{}.page_size;
    pack->add_option("--page-size", page_size, "edge of a texture page, px (default 4096)")
        ->check(CLI::Range(16, 16384));

    std::string thumb_in, thumb_out;
    int thumb_size = 128;
    std::uint64_t thumb_seed = 1;
    auto* thumb =
        app.add_subcommand("thumbnail", "a preview PNG of a coating on a sphere, from the data itself");
    thumb->add_option("dataset", thumb_in, "dataset file, or synth:NAME")->required();
    thumb->add_option("--out", thumb_out, "PNG file to write")->required();
    thumb->add_option("--size", thumb_size, "edge in pixels (default 128)")->check(CLI::Range(8, 2048));
    thumb->add_option("--seed", thumb_seed, "seed for synth:NAME (default 1)");

    std::string life_in;
    std::uint64_t life_seed = 1;
    int life_patch = 24, life_top = 16;
    double life_step = 1.0;
    auto* life = app.add_subcommand(
        "lifetime", "the pixel-lifetime experiment: camera at 45 deg, light sweeping the plane (JSON)");
    life->add_option("--dataset", life_in, "dataset file, or synth:NAME")->required();
    life->add_option("--seed", life_seed, "seed for synth:NAME (default 1)");
    ModelArgs life_model;
    life_model.add_to(life);
    PitchArgs life_pitch;
    life_pitch.add_to(life, " (default 350 DPI, the paper's)");
    life->add_option("--patch", life_patch, "patch edge in pixels (default 24)")->check(CLI::Range(1, 512));
    life->add_option("--step", life_step, "light step, degrees (default 1)")->check(CLI::Range(0.05, 10.0));
    life->add_option("--top", life_top, "pixels of highest contrast measured (default 16)")
        ->check(CLI::Range(1, 100000));

    std::string report_out;
    bool report_quick = false;
    auto* report =
        app.add_subcommand("report", "the fidelity report: every representation against the model (HTML)");
    report->add_option("--out", report_out, "folder for index.html, report.json and the plots")->required();
    report->add_flag("--quick", report_quick, "small images, few frames and presets (under 2 minutes)");

    std::string fit_in, fit_against, fit_out;
    std::uint64_t fit_seed = 1;
    auto* fit = app.add_subcommand("fit-specular", "fit the BTF specular fix's lobe and store it in a copy");
    fit->add_option("dataset", fit_in, "BTF dataset file")->required();
    fit->add_option("--against", fit_against, "synth:NAME: fit against the exact model (default: the data)");
    fit->add_option("--seed", fit_seed, "seed for synth:NAME (default 1)");
    fit->add_option("--out", fit_out, "dataset file to write")->required();

    cli::Commands commands;
    cli::add_import_commands(commands);
    std::vector<CLI::App*> command_apps;
    for (auto& c : commands) command_apps.push_back(c->add_to(app));

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e) == 0 ? 0 : 2;
    }
    if (!log_level.empty()) {
        static const std::pair<const char*, LogLevel> levels[] = {{"debug", LogLevel::debug},
                                                                  {"info", LogLevel::info},
                                                                  {"warning", LogLevel::warning},
                                                                  {"error", LogLevel::error},
                                                                  {"quiet", LogLevel::quiet}};
        bool found = false;
        for (auto& [name, level] : levels)
            if (log_level == name) set_log_level(level), found = true;
        if (!found) return fail("option --log-level: unknown level '" + log_level + "'", 2);
    }

    try {
        if (*plan) return run_plan(plan_args, format);
        if (*synth) return run_synth(synth_args, preset, tile_size, seed, out, synth_model, synth_pitch);
        if (*lookup)
            return run_lookup(dataset, wi, wv, uv, lookup_seed, threads, lookup_specular, lookup_model,
                              synth_pixels, lookup_binary);
        if (*pack) return run_pack(pack_in, pack_out, pack_specular, page_size);
        if (*fit) return run_fit_specular(fit_in, fit_against, fit_seed, fit_out);
        if (*thumb) return run_thumbnail(thumb_in, thumb_out, thumb_size, thumb_seed);
        if (*life)
            return run_lifetime(life_in, life_seed, life_model, life_pitch, life_patch, life_step, life_top);
        if (*report) return run_report(report_out, report_quick);
        for (size_t k = 0; k < commands.size(); ++k)
            if (*command_apps[k]) return commands[k]->run();
    } catch (const std::exception& e) {
        return fail(std::string("unexpected failure: ") + e.what());
    }
    return 2;
}
