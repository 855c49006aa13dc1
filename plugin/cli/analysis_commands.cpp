// analysis_commands.cpp — lifetime: the paper's pixel-lifetime experiment.
// (The fidelity report is the Python package tools/report, which calls
// `ecoat lookup --binary`.)
#include <iostream>
#include <nlohmann/json.hpp>

#include "command.h"
#include "ecoat/analysis.h"
#include "ecoat/dataset.h"
#include "ecoat/lookup.h"
#include "options.h"

namespace ecoat::cli {

namespace {

// The paper's pixel-lifetime experiment (docs/cli.md) on a model or a dataset, as
// JSON: the medians over the highest-contrast pixels and the top pixel's curve.
class LifetimeCommand final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* cmd = app.add_subcommand(
            "lifetime", "the pixel-lifetime experiment: camera at 45 deg, light sweeping the plane (JSON)");
        cmd->add_option("--dataset", spec_, "dataset file, or synth:NAME")->required();
        add_seed_option(cmd, seed_, "seed for synth:NAME (default 1)");
        model_.add_to(cmd);
        pitch_.add_to(cmd, " (default 350 DPI, the paper's)");
        cmd->add_option("--patch", patch_, "patch edge in pixels (default 24)")->check(CLI::Range(1, 512));
        cmd->add_option("--step", step_, "light step, degrees (default 1)")->check(CLI::Range(0.05, 10.0));
        cmd->add_option("--top", top_, "pixels of highest contrast measured (default 16)")
            ->check(CLI::Range(1, 100000));
        return cmd;
    }

    int run() override
    {
        auto params = model_.parameters();
        if (!params) return fail(params);
        std::shared_ptr<const Evaluator> ev;
        const double pitch_mm = pitch_.pitch_mm().value_or(25.4 / 350.0);  // the paper's 350 DPI
        double tile_mm = 0.0;
        if (auto preset = synth_preset(spec_)) {
            auto model = make_coating_model(*preset, seed_, *params);
            if (!model) return fail("option --dataset: " + model.error(), 2);
            tile_mm = (*model)->tile_size_mm();
            ev = std::make_shared<ModelEvaluator>(*model, pitch_mm / tile_mm);
        } else {
            if (model_.given()) return fail("option --param: model parameters are for synth:NAME only", 2);
            auto d = read_dataset(spec_);
            if (!d) return fail(d.error());
            tile_mm = d->header.tile_size_mm;
            ev = std::make_shared<DatasetEvaluator>(std::make_shared<const Dataset>(d.take()));
        }
        LifetimeSweep sweep = lifetime_sweep(*ev, pitch_mm / tile_mm, patch_, step_, top_);
        nlohmann::ordered_json j = {{"dataset", spec_},
                                    {"pixel_um", pitch_mm * 1000.0},
                                    {"patch_px", patch_},
                                    {"top", top_},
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

private:
    std::string spec_;
    std::uint64_t seed_ = 1;
    ModelArgs model_;
    PitchArgs pitch_;
    int patch_ = 24, top_ = 16;
    double step_ = 1.0;
};

}  // namespace

void add_analysis_commands(Commands& out)
{
    out.push_back(std::make_unique<LifetimeCommand>());
}

}  // namespace ecoat::cli
