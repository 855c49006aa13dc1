#include "ecoat/pack_manifest.h"

#include "ecoat/pack.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "ecoat/contract.h"
#include "ecoat/plan.h"
#include "ecoat/shader_inputs.h"
#include "pack/pack_pvt.h"

namespace ecoat {

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using R = Result<PackManifest>;

constexpr std::uintmax_t kMaxManifestBytes = 16u << 20;  // ecoat's are a few kB
constexpr std::int64_t kMaxSlots = std::int64_t(1) << 24;

bool finite_number(const json& v)
{
    return v.is_number() && std::isfinite(v.get<double>());
}

bool whole(const json& v, std::int64_t low, std::int64_t high)
{
    return v.is_number_integer() && v.get<std::int64_t>() >= low && v.get<std::int64_t>() <= high;
}

// Why `v` is not a plain file name of the pack, or empty.
std::string name_problem(const json& v)
{
    if (!v.is_string() || v.get_ref<const std::string&>().empty()) return "a file name that is not text";
    const std::string& n = v.get_ref<const std::string&>();
    if (n.find('/') != std::string::npos || n.find('\\') != std::string::npos ||
        n.find('\0') != std::string::npos || n[0] == '.')
        return "the file name '" + n + "' is not a plain file name of the pack";
    return {};
}

std::string numbers_problem(const json& v, const std::string& what)
{
    if (v.is_array()) {
        if (v.empty() || v.size() > 4 || !std::all_of(v.begin(), v.end(), finite_number))
            return what + " is not a list of finite numbers";
        return {};
    }
    if (!finite_number(v)) return what + " is not a finite number";
    return {};
}

std::string check(const json& j, PackManifest& m)
{
    if (!j.is_object()) return "not a JSON object";
    if (!whole(j.value("format_version", json()), kPackFormatVersion, kPackFormatVersion))
        return "not of the pack format this ecoat writes (" + std::to_string(kPackFormatVersion) + ")";
    const json rep = j.value("representation", json());
    if (!rep.is_string() || !parse_representation(rep.get<std::string>()))
        return "its representation is not one ecoat knows";
    m.representation = rep.get<std::string>();
    if (!whole(j.value("slot_count", json()), 1, kMaxSlots))
        return "its slot count is not a positive whole number";
    m.slot_count = j["slot_count"].get<int>();
    const json mm = j.value("tile_size_mm", json());
    if (!finite_number(mm) || !(mm.get<double>() > 0.0)) return "its tile size is not a positive number";
    for (const char* key : {"max_elevation", "closure_fit_residual"})
        if (j.contains(key) && !finite_number(j[key]))
            return std::string("its '") + key + "' is not a finite number";
    const json pages = j.value("atlas_pages", json());
    if (!pages.is_array() || pages.empty() || pages.size() > size_t(kMaxAtlasPages))
        return "its atlas pages are not a list of 1 to " + std::to_string(kMaxAtlasPages) + " names";
    for (const json& p : pages) {
        if (std::string why = name_problem(p); !why.empty()) return why;
        m.atlas_pages.push_back(p.get<std::string>());
    }
    if (std::string why = name_problem(j.value("cells", json())); !why.empty()) return why;
    m.cells = j["cells"].get<std::string>();
    const json inputs = j.value("shader_inputs", json()), file_inputs = j.value("shader_file_inputs", json());
    if (!inputs.is_object() || !file_inputs.is_array()) return "its shader inputs are malformed";
    std::vector<std::string> listed;
    for (const json& k : file_inputs) {
        if (!k.is_string() || !inputs.contains(k.get<std::string>()))
            return "a shader file input names no shader input";
        listed.push_back(k.get<std::string>());
        if (std::string why = name_problem(inputs[k.get<std::string>()]); !why.empty())
            return "shader input '" + k.get<std::string>() + "': " + why;
    }
    for (const auto& [key, value] : inputs.items()) {
        if (std::find(listed.begin(), listed.end(), key) != listed.end()) continue;
        // A text value not listed as a file would reach the shader as is.
        if (std::string why = numbers_problem(value, "shader input '" + key + "'"); !why.empty()) return why;
    }
    if (j.contains("native")) {
        const json& native = j["native"];
        if (!native.is_object()) return "its Native block is not an object";
        for (const auto& [key, value] : native.items()) {
            const bool file = key == "flake_normal" || key == "flake_color" || key == "flake_roughness" ||
                              key == "view_color";
            const std::string why =
                file ? name_problem(value) : numbers_problem(value, "Native '" + key + "'");
            if (!why.empty()) return why;
        }
    }
    const json files = j.value("files", json());
    if (!files.is_object()) return "its file records are malformed";
    for (const auto& [name, record] : files.items()) {
        if (std::string why = name_problem(json(name)); !why.empty()) return why;
        const json sha = record.is_object() ? record.value("sha1", json()) : json();
        if (!record.is_object() || !whole(record.value("bytes", json()), 0, std::int64_t(1) << 40) ||
            !sha.is_string() || sha.get_ref<const std::string&>().size() != 40 ||
            sha.get_ref<const std::string&>().find_first_not_of("0123456789abcdefABCDEF") !=
                std::string::npos)
            return "its record of '" + name + "' has no size or SHA-1";
        m.files.push_back(name);
    }
    return {};
}

}  // namespace

Result<PackManifest> parse_pack_manifest(std::string_view text)
{
    // Nesting beyond what a manifest has is cut off while parsing.
    const json::parser_callback_t shallow = [](int depth, json::parse_event_t, json&) { return depth <= 16; };
    const json j = json::parse(text.begin(), text.end(), shallow, false);
    if (j.is_discarded()) return R::failure("not valid JSON");
    PackManifest m;
    if (std::string why = check(j, m); !why.empty()) return R::failure(why);
    return m;
}

Result<PackManifest> read_pack_manifest(const fs::path& folder)
{
    const fs::path path = folder / kPackManifestFile;
    const std::string at = "pack manifest '" + path.string() + "': ";
    std::error_code ec;
    const fs::file_status st = fs::symlink_status(path, ec);
    if (!fs::exists(st)) return R::failure(at + "no such file");
    if (!fs::is_regular_file(st)) return R::failure(at + "not a regular file");
    if (fs::file_size(path, ec) > kMaxManifestBytes || ec) return R::failure(at + "too large to be ecoat's");
    std::ifstream in(path, std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    if (!in && !in.eof()) return R::failure(at + "cannot read it");
    auto m = parse_pack_manifest(text.str());
    if (!m) return R::failure(at + m.error());
    return m;
}

// ---- The manifest as the pack writes it (pack_pvt.h) ----------------------

namespace pack {

namespace {

// One axis of the grid as the shader's inputs NAME_kind, NAME_count and
// NAME_step (a fixed axis has no step; 1 keeps the shader's division defined).
void add_axis_inputs(nlohmann::json& inputs, const std::string& name, const Axis& a)
{
    inputs[name + "_kind"] = static_cast<int>(a.kind);
    inputs[name + "_count"] = a.count;
    inputs[name + "_step"] = a.step > 0.0 ? a.step : 1.0;
}

}  // namespace

Result<nlohmann::json> manifest_json(const PackContents& contents, const nlohmann::json& files)
{
    using R = Result<nlohmann::json>;
    const Dataset& d = contents.layout;
    const AtlasLayout& atlas = contents.atlas;
    const std::vector<std::string>& pages = contents.pages;
    const SpecularLobe& lobe = contents.lobe;
    const ClosureFit& fit = contents.fit;
    const nlohmann::json& native = contents.native;
    const std::string& source_path = contents.source_path;
    const bool btf = d.header.plan.representation == Representation::btf;
    const AngularGrid& g = d.plan.grid;
    const CellsSize cells = cells_size(d);
    const MeansSize means = means_size(d.slot_count());
    // The shader's inputs that the pack decides, keyed by the shader's own
    // parameter names (osl/ecoat_coating.osl): the add-on copies them onto the
    // Script node as they are, and only makes the file names in
    // "shader_file_inputs" absolute. Unused atlas inputs repeat page 0.
    nlohmann::json inputs = nlohmann::json::object();
    for (int p = 0; p < kMaxAtlasPages; ++p)
        inputs["atlas" + std::to_string(p)] = pages[p < int(pages.size()) ? size_t(p) : 0];
    inputs["cells"] = kCellsFile;
    inputs["corners"] = kCornersFile;
    inputs["pattern"] = kPatternFile;
    inputs["means"] = kMeansFile;
    inputs["means_width"] = means.width;
    inputs["means_height"] = means.height;
    inputs["atlas_gutter_x"] = atlas.gutter_x;
    inputs["atlas_gutter_y"] = atlas.gutter_y;
    inputs["atlas_mip"] = atlas.mip ? 1 : 0;
    inputs["slots_per_page"] = atlas.pages.slots_per_page;
    inputs["tile_width"] = atlas.tile_width;
    inputs["tile_height"] = atlas.tile_height;
    inputs["atlas_columns"] = atlas.pages.columns;
    inputs["atlas_width"] = atlas.page_width();
    inputs["atlas_height"] = atlas.page_height();
    inputs["cells_width"] = cells.width;
    inputs["cells_height"] = cells.height;
    add_axis_inputs(inputs, "theta_h", g.theta_h);
    add_axis_inputs(inputs, "theta_d", g.theta_d);
    add_axis_inputs(inputs, "phi_d", g.phi_d);
    add_axis_inputs(inputs, "phi_h", g.phi_h);
    inputs["phi_d_fixed"] = g.phi_d.fixed_value;
    inputs["refraction_ior"] = d.header.plan.refraction_ior;
    inputs["btf"] = btf ? 1 : 0;
    inputs["specular"] = lobe.enabled ? 1 : 0;
    inputs["specular_k"] = lobe.k;
    inputs["specular_color"] = {lobe.color.r, lobe.color.g, lobe.color.b};
    inputs["specular_alpha"] = lobe.alpha;
    inputs["diffuse_albedo"] = {fit.diffuse.r, fit.diffuse.g, fit.diffuse.b};
    inputs["glossy_color"] = {fit.glossy.r, fit.glossy.g, fit.glossy.b};
    inputs["glossy_roughness"] = fit.glossy_roughness;
    inputs["coat_weight"] = fit.coat_weight;
    inputs["coat_ior"] = fit.coat_ior;
    inputs["coat_roughness"] = fit.coat_roughness;
    // Every input the shader's list gives the pack, and no other.
    const std::vector<std::string> owned = pack_input_names(false);
    for (const std::string& name : owned) {
        if (!inputs.contains(name))
            return R::failure("pack: the shader input '" + name + "' was not written");
    }
    if (inputs.size() != owned.size()) return R::failure("pack: a shader input is not in osl/ecoat_inputs.h");
    const nlohmann::json file_inputs = pack_input_names(true);

    return nlohmann::json{
        {"format_version", kPackFormatVersion},
        {"representation", representation_name(d.header.plan.representation)},
        {"slot_count", d.slot_count()},
        {"closure_fit_residual", fit.residual},
        {"tile_size_mm", d.header.tile_size_mm},
        {"max_elevation", d.header.plan.max_elevation},
        {"atlas_pages", pages},
        {"cells", kCellsFile},
        {"source", d.header.source},
        {"source_dataset", source_path.empty() ? "" : fs::absolute(source_path).string()},
        {"shader_inputs", inputs},
        {"shader_file_inputs", file_inputs},
        {"native", native},
        {"files", files},
    };
}

}  // namespace pack

}  // namespace ecoat
