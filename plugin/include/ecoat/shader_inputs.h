// ecoat/shader_inputs.h — the Measured shader's inputs as C++ sees them: each
// input's name and owner, from osl/ecoat_inputs.h, the one list (the shader's
// parameters and the add-on's owner table come from it too).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "ecoat_inputs.h"

namespace ecoat {

/// Who sets a shader input (osl/ecoat_inputs.h says what each means).
enum class InputOwner { kPack, kPackFile, kLinked, kArtist, kScene };

struct ShaderInput {
    std::string_view name;
    InputOwner owner;
};

#define ECOAT_OWNER_PACK InputOwner::kPack
#define ECOAT_OWNER_PACK_FILE InputOwner::kPackFile
#define ECOAT_OWNER_LINKED InputOwner::kLinked
#define ECOAT_OWNER_ARTIST InputOwner::kArtist
#define ECOAT_OWNER_SCENE InputOwner::kScene
#define ECOAT_CPP_INPUT(type, name, def, owner, s, member, doc, meta) ShaderInput{#name, ECOAT_OWNER_##owner},

/// Every input but the lights', in the shader's order.
inline constexpr ShaderInput kShaderInputs[] = {ECOAT_SHADER_INPUTS(ECOAT_CPP_INPUT)};

#undef ECOAT_CPP_INPUT
#undef ECOAT_OWNER_PACK
#undef ECOAT_OWNER_PACK_FILE
#undef ECOAT_OWNER_LINKED
#undef ECOAT_OWNER_ARTIST
#undef ECOAT_OWNER_SCENE

/// The names of the inputs the pack decides (PACK and PACK_FILE), or only its
/// files (PACK_FILE), in the shader's order.
inline std::vector<std::string> pack_input_names(bool files_only)
{
    std::vector<std::string> names;
    for (const ShaderInput& in : kShaderInputs) {
        if (in.owner == InputOwner::kPackFile || (!files_only && in.owner == InputOwner::kPack))
            names.emplace_back(in.name);
    }
    return names;
}

}  // namespace ecoat
