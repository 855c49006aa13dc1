// world_command.cpp — world: the world's light table for the shader
// (ecoat/world.h), from an equirectangular image or a uniform colour.
#include <OpenImageIO/imageio.h>

#include <filesystem>

#include "command.h"
#include "ecoat/atomic_file.h"
#include "ecoat/log.h"
#include "ecoat/world.h"
#include "options.h"
#include "outputs.h"

namespace ecoat::cli {

namespace {

namespace fs = std::filesystem;

// The largest --color component and --strength: their product, times the
// table's 4 pi, stays far inside a float.
constexpr double kBrightest = 1e9;

class WorldCommand final : public Command {
public:
    CLI::App* add_to(CLI::App& app) override
    {
        auto* cmd =
            app.add_subcommand("world", "the world's light table for the shader, from an environment image");
        auto* image =
            cmd->add_option("--image", image_, "equirectangular environment image (any OpenImageIO reads)");
        auto* color = cmd->add_option("--color", color_, "a uniform world of this colour, R,G,B");
        image->excludes(color);
        cmd->add_option("--strength", strength_, "the Background's strength (default 1)");
        cmd->add_option("--rotation", rotation_, "the Mapping node's rotation, Euler XYZ in radians, X,Y,Z");
        cmd->add_option("--resolution", resolution_,
                        "rows of the grid the distribution is built on (default 256)")
            ->check(CLI::Range(4, 4096));
        cmd->add_option("--colorspace", colorspace_,
                        "the image's colour space (converted to scene linear with OpenColorIO)");
        cmd->add_option("--ocio-config", ocio_config_, "the OpenColorIO config naming it (default: $OCIO)");
        cmd->add_option("--out", out_, "the table to write (.exr)")->required();
        cmd->add_option(
            "--map", map_,
            "also the world's map (.exr): its radiance and the table's pdf per direction, for the "
            "shader's draws from the fitted closures' lobes");
        cmd->add_flag("--overwrite", overwrite_, "replace --out and --map even where they are not ecoat's");
        return cmd;
    }

    int run() override
    {
        WorldOptions o;
        o.image = image_;
        o.strength = strength_;
        o.resolution = resolution_;
        o.colorspace = colorspace_;
        o.ocio_config = ocio_config_;
        if (image_.empty() && color_.empty()) return fail("option --image or --color is required", 2);
        if (!color_.empty()) {
            auto c = parse_triple(color_);
            if (!c || (*c)[0] < 0 || (*c)[1] < 0 || (*c)[2] < 0 || (*c)[0] > kBrightest ||
                (*c)[1] > kBrightest || (*c)[2] > kBrightest)
                return fail("option --color: expected R,G,B in 0..1e9, got '" + color_ + "'", 2);
            o.color = Rgb{float((*c)[0]), float((*c)[1]), float((*c)[2])};
        }
        if (!rotation_.empty()) {
            auto r = parse_triple(rotation_);
            if (!r) return fail("option --rotation: expected X,Y,Z in radians, got '" + rotation_ + "'", 2);
            o.rotation = {(*r)[0], (*r)[1], (*r)[2]};
        }
        if (!(strength_ >= 0.0) || !(strength_ <= kBrightest))
            return fail("option --strength: expected a number in 0..1e9", 2);
        if (fs::path(out_).extension() != ".exr") return fail("option --out: the table is an .exr file", 2);
        if (!map_.empty() && fs::path(map_).extension() != ".exr")
            return fail("option --map: the map is an .exr file", 2);
        std::error_code same_ec;
        auto normal = [](const std::string& p) { return fs::absolute(fs::path(p)).lexically_normal(); };
        if (!map_.empty() && (normal(map_) == normal(out_) || fs::equivalent(map_, out_, same_ec)))
            return fail(
                "options --out and --map: the table and the map need two files, got '" + out_ + "' twice", 2);
        // Both folders checked first, so that the message names the path
        // given, not a temporary name beside it.
        for (const std::string& target : {out_, map_}) {
            if (target.empty()) continue;
            const fs::path folder = fs::absolute(fs::path(target)).parent_path();
            std::error_code dir_ec;
            if (!fs::is_directory(folder, dir_ec))
                return fail("cannot write '" + target + "': the folder '" + folder.string() +
                            "' does not exist");
        }
        // Never overwrites an input or a file ecoat did not write.
        const std::vector<std::string> inputs = {image_, ocio_config_};
        if (int code = check_output_file("--out", out_, inputs, OutputKind::world_table, overwrite_))
            return code;
        if (!map_.empty())
            if (int code = check_output_file("--map", map_, inputs, OutputKind::world_map, overwrite_))
                return code;
        auto light = world_light(o);
        if (!light) return fail(light);
        // Each file through an AtomicFile, the two renamed over their targets
        // only when both are whole (the map first), so a failed map leaves no
        // new table beside an old map (nor the other way round).
        std::vector<std::string> targets;
        if (!map_.empty()) targets.push_back(map_);
        targets.push_back(out_);
        CommitTogether together(targets);
        Status st = write_world_table(light->samples, out_);
        if (st && !map_.empty()) st = write_world_map(light->map, map_);
        if (st) st = together.commit();
        if (!st) return fail(st);
        log_info("wrote the world's light table " + out_ + (map_.empty() ? "" : " and its map " + map_));
        return 0;
    }

private:
    std::string image_, color_, rotation_, out_, map_, colorspace_, ocio_config_;
    double strength_ = 1.0;
    int resolution_ = 256;
    bool overwrite_ = false;
};

}  // namespace

void add_world_commands(Commands& out)
{
    out.push_back(std::make_unique<WorldCommand>());
}

}  // namespace ecoat::cli
