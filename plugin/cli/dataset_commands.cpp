// dataset_commands.cpp — plan, synth, lookup, pack, fit-specular, thumbnail.
#include <OpenImageIO/strutil.h>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <sstream>

#include "command.h"
#include "ecoat/coating_model.h"
#include "ecoat/dataset.h"
#include "ecoat/log.h"
#include "ecoat/lookup.h"
#include "ecoat/pack.h"
#include "ecoat/plan.h"
#include "ecoat/reference.h"
#include "ecoat/synth.h"
#include "options.h"
#include "outputs.h"

namespace ecoat::cli {

namespace {

class PlanCommand final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* cmd = app.add_subcommand("plan", "print a sampling plan (capture recipe)");
        plan_.add_to(cmd, true);
        cmd->add_option("--format", format_, "json or csv")->check(CLI::IsMember({"json", "csv"}));
        return cmd;
    }

    int run() override
    {
        auto o = plan_.options();
        if (!o) return fail(o);
        auto plan = make_sampling_plan(*o);
        if (!plan) return fail(plan_error_as_option(plan.error()), 2);
        if (format_ == "csv") {
            std::printf("theta_i,phi_i,theta_v,phi_v,theta_h,theta_d,phi_h,phi_d\n");
            for (const auto& s : plan->samples)
                std::printf("%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n", s.theta_i, s.phi_i, s.theta_v,
                            s.phi_v, s.theta_h, s.theta_d, s.phi_h, s.phi_d);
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

private:
    PlanArgs plan_;
    std::string format_ = "json";
};

class SynthCommand final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* cmd = app.add_subcommand("synth", "sample a procedural coating into a dataset");
        cmd->add_option("--preset", options_.preset, OIIO::Strutil::join(coating_preset_names(), ", "))
            ->required();
        model_.add_to(cmd);
        plan_.add_to(cmd, false);
        cmd->add_option("--tile-size", options_.tile_size, "tile edge in pixels (default 64)")
            ->check(CLI::Range(1, 4096));
        add_seed_option(cmd, options_.seed, "random seed (default 1)");
        cmd->add_option("--out", out_, "dataset file to write (.exr)")->required();
        cmd->add_flag("--overwrite", overwrite_, "replace --out even where it is not an ecoat dataset");
        pitch_.add_to(cmd, " (sets the tile's size to tile px x pitch)");
        return cmd;
    }

    int run() override
    {
        if (int code = check_output_file("--out", out_, {model_.file}, OutputKind::dataset, overwrite_))
            return code;
        auto plan = plan_.options();
        if (!plan) return fail(plan);
        auto params = model_.parameters();
        if (!params) return fail(params);
        options_.plan = *plan;
        options_.parameters = *params;
        options_.pixel_pitch_mm = pitch_.pitch_mm();
        auto d = synthesize_dataset(options_);
        if (!d) return fail(plan_error_as_option(d.error()), d.invalid_argument() ? 2 : 1);
        if (Status st = write_dataset(*d, out_); !st) return fail(st);
        log_info("wrote " + out_ + " (" + std::to_string(d->slot_count()) + " images of " +
                 std::to_string(options_.tile_size) + "x" + std::to_string(options_.tile_size) + " px)");
        return 0;
    }

private:
    SynthOptions options_;
    PlanArgs plan_;
    ModelArgs model_;
    PitchArgs pitch_;
    std::string out_;
    bool overwrite_ = false;
};

class LookupCommand final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* cmd =
            app.add_subcommand("lookup", "interpolated BRDF (r g b, 1/sr); queries on stdin without --wi");
        cmd->add_option("--dataset", dataset_, "dataset file, or synth:NAME for the exact model")->required();
        auto* wi = wi_option_ = cmd->add_option("--wi", wi_, "light direction THETA,PHI (degrees)");
        auto* wv = cmd->add_option("--wv", wv_, "camera direction THETA,PHI (degrees)")->needs(wi);
        wi->needs(wv);
        cmd->add_option("--uv", uv_, "tile position U,V in [0,1), wrapping (default 0.5,0.5)");
        add_seed_option(cmd, seed_, "seed for synth:NAME (default 1)");
        cmd->add_option("--threads", threads_, "threads for batch queries (0: all cores)")
            ->check(CLI::Range(0, 4096));
        specular_.add_to(cmd);
        model_.add_to(cmd);
        cmd->add_flag("--binary", binary_,
                      "stdin: 6 little-endian float64 per query (theta_i phi_i theta_v phi_v u v); stdout: 3 "
                      "float32")
            ->excludes(wi);
        cmd->add_option(
               "--synth-pixels", synth_pixels_,
               "synth:NAME: average each query over a pixel of a tile this many px wide (0: a point)")
            ->check(CLI::Range(0, 4096));
        return cmd;
    }

    int run() override
    {
        auto options = specular_.options();
        if (!options) return fail(options);
        auto params = model_.parameters();
        if (!params) return fail(params);
        options->model_parameters = *params;
        options->model_pixel = synth_pixels_ > 0 ? 1.0 / synth_pixels_ : 0.0;
        auto ev = open_evaluator(dataset_, seed_, *options);
        if (!ev) return fail(ev.error());
        if (wi_option_->count() > 0) return run_one(**ev);
        std::vector<LookupQuery> queries;
        if (int code = binary_ ? read_binary(queries) : read_text(queries); code != 0) return code;
        std::vector<Rgb> results(queries.size());
        evaluate_batch(**ev, queries, results, threads_);
        return binary_ ? write_binary(results) : write_text(results);
    }

private:
    int run_one(const Evaluator& ev) const
    {
        auto i = parse_direction(wi_, "--wi");
        auto v = parse_direction(wv_, "--wv");
        auto t = parse_pair(uv_.empty() ? "0.5,0.5" : uv_, "--uv");
        if (!i) return fail(i);
        if (!v) return fail(v);
        if (!t) return fail(t);
        LookupQuery q{direction_deg(i->first, i->second), direction_deg(v->first, v->second), t->first,
                      t->second};
        Rgb c = ev.evaluate(q);
        std::printf("%.9g %.9g %.9g\n", c.r, c.g, c.b);
        return 0;
    }

    // Six little-endian float64 per query in.
    static int read_binary(std::vector<LookupQuery>& queries)
    {
        static_assert(std::endian::native == std::endian::little,
                      "the binary lookup format is little-endian");
        // Read in blocks: an istreambuf_iterator over std::cin (synchronised
        // with stdio) reads a byte per call, 12 MB/s.
        constexpr size_t kQueryBytes = 6 * sizeof(double);
        std::vector<char> in;
        std::vector<char> block(size_t(1) << 20);
        for (size_t got; (got = std::fread(block.data(), 1, block.size(), stdin)) > 0;) {
            in.insert(in.end(), block.begin(), block.begin() + std::ptrdiff_t(got));
            if (in.size() > kMaxQueries * kQueryBytes) return too_many_queries();
        }
        if (std::ferror(stdin)) return fail("standard input: read failed");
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
            if (!direction_in_range(q[0], q[1]) || !direction_in_range(q[2], q[3]))
                return fail("standard input: query " + std::to_string(k + 1) + ": " + kDirectionRange, 2);
            queries[k] = {direction_deg(q[0], q[1]), direction_deg(q[2], q[3]), q[4], q[5]};
        }
        return 0;
    }

    static int read_text(std::vector<LookupQuery>& queries)
    {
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
            if (!direction_in_range(ti, pi) || !direction_in_range(tv, pv))
                return fail("standard input line " + std::to_string(number) + ": " + kDirectionRange +
                                ", got '" + line + "'",
                            2);
            queries.push_back({direction_deg(ti, pi), direction_deg(tv, pv), u, v});
            if (queries.size() > kMaxQueries) return too_many_queries();
        }
        return 0;
    }

    // All queries are read before any is answered (a bad one fails the run
    // with nothing printed), so their number is bounded: standard input that
    // never ends (/dev/zero, a stuck pipe) is refused, not read until memory
    // runs out.
    static constexpr size_t kMaxQueries = size_t(1) << 24;
    static int too_many_queries()
    {
        return fail("standard input: more than " + std::to_string(kMaxQueries) +
                        " queries; give them in several runs",
                    2);
    }

    // Three float32 per result out.
    static int write_binary(const std::vector<Rgb>& results)
    {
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

    static int write_text(const std::vector<Rgb>& results)
    {
        std::string out;
        char buf[96];
        for (const Rgb& c : results) {
            std::snprintf(buf, sizeof buf, "%.9g %.9g %.9g\n", c.r, c.g, c.b);
            out += buf;
        }
        if (std::fwrite(out.data(), 1, out.size(), stdout) != out.size() || std::fflush(stdout) != 0)
            return fail("standard output: write failed");
        return 0;
    }

    std::string dataset_, wi_, wv_, uv_;
    CLI::Option* wi_option_ = nullptr;
    std::uint64_t seed_ = 1;
    int threads_ = 0, synth_pixels_ = 0;
    bool binary_ = false;
    SpecularArgs specular_;
    ModelArgs model_;
};

class PackCommand final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* cmd = app.add_subcommand("pack", "write the textures the OSL shader reads");
        cmd->add_option("dataset", dataset_, "dataset file")->required();
        cmd->add_option("--out", out_, "output folder")->required();
        specular_.add_to(cmd);
        cmd->add_option("--page-size", pack_.page_size,
                        "edge of a texture page, px (default " + std::to_string(kDefaultPageSize) + ")")
            ->check(CLI::Range(16, 16384));
        return cmd;
    }

    int run() override
    {
        if (int code = check_output_folder("--out", out_, {dataset_})) return code;
        auto options = specular_.options();
        if (!options) return fail(options);
        if (Status st = pack_dataset_file(dataset_, out_, *options, pack_); !st) return fail(st);
        log_info("packed " + dataset_ + " into " + out_);
        return 0;
    }

private:
    std::string dataset_, out_;
    SpecularArgs specular_;
    PackOptions pack_;
};

class FitSpecularCommand final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* cmd =
            app.add_subcommand("fit-specular", "fit the BTF specular fix's lobe and store it in a copy");
        cmd->add_option("dataset", dataset_, "BTF dataset file")->required();
        cmd->add_option("--against", against_, "synth:NAME: fit against the exact model (default: the data)");
        add_seed_option(cmd, seed_, "seed for synth:NAME (default 1)");
        cmd->add_option("--out", out_, "dataset file to write")->required();
        cmd->add_flag("--overwrite", overwrite_, "replace --out even where it is not an ecoat dataset");
        return cmd;
    }

    int run() override
    {
        if (int code = check_output_file("--out", out_, {dataset_}, OutputKind::dataset, overwrite_))
            return code;
        auto d = read_dataset(dataset_);
        if (!d) return fail(d.error());
        if (d->header.plan.representation != Representation::btf)
            return fail("dataset '" + dataset_ + "': the specular fix is for BTF datasets, this one is " +
                            std::string(representation_name(d->header.plan.representation)),
                        2);
        std::shared_ptr<const CoatingModel> truth;
        if (!against_.empty()) {
            auto preset = synth_preset(against_);
            if (!preset) return fail("option --against: expected synth:NAME, got '" + against_ + "'", 2);
            auto model = make_coating_model(*preset, seed_);
            if (!model) return fail("option --against: " + model.error(), 2);
            truth = *model;
        }
        d->header.specular = fit_btf_specular(*d, truth.get());
        const SpecularLobe& l = d->header.specular;
        std::printf("k %.6g c_s %.6g,%.6g,%.6g alpha %.6g\n", l.k, l.color.r, l.color.g, l.color.b, l.alpha);
        if (Status st = write_dataset(*d, out_); !st) return fail(st);
        return 0;
    }

private:
    std::string dataset_, against_, out_;
    std::uint64_t seed_ = 1;
    bool overwrite_ = false;
};

class ThumbnailCommand final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* cmd =
            app.add_subcommand("thumbnail", "a preview PNG of a coating on a sphere, from the data itself");
        cmd->add_option("dataset", dataset_, "dataset file, or synth:NAME")->required();
        cmd->add_option("--out", out_, "PNG file to write")->required();
        cmd->add_option("--size", size_, "edge in pixels (default 128)")->check(CLI::Range(8, 2048));
        add_seed_option(cmd, seed_, "seed for synth:NAME (default 1)");
        cmd->add_flag("--overwrite", overwrite_, "replace --out even where it is not an ecoat thumbnail");
        return cmd;
    }

    int run() override
    {
        if (int code = check_output_file("--out", out_, {dataset_}, OutputKind::thumbnail, overwrite_))
            return code;
        auto ev = open_evaluator(dataset_, seed_);
        if (!ev) return fail(ev.error());
        Image img = render_sphere(**ev, size_, Vec3{-0.5, 0.6, 1.0});
        if (Status st = write_preview_png(img, out_); !st) return fail(st);
        return 0;
    }

private:
    std::string dataset_, out_;
    int size_ = 128;
    std::uint64_t seed_ = 1;
    bool overwrite_ = false;
};

}  // namespace

void add_dataset_commands(Commands& out)
{
    out.push_back(std::make_unique<PlanCommand>());
    out.push_back(std::make_unique<SynthCommand>());
    out.push_back(std::make_unique<LookupCommand>());
    out.push_back(std::make_unique<PackCommand>());
    out.push_back(std::make_unique<FitSpecularCommand>());
    out.push_back(std::make_unique<ThumbnailCommand>());
}

}  // namespace ecoat::cli
