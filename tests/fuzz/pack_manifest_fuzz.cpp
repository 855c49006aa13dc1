// A libFuzzer target for the pack manifest reader (ecoat/pack_manifest.h),
// built by `./run fuzz` with AddressSanitizer and UndefinedBehaviorSanitizer:
// each input is the text of an ecoat_pack.json. Whatever the bytes, the reader
// answers with a message or a manifest, never throws, and a manifest it
// accepts names only plain file names of the pack's folder.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "ecoat/pack_manifest.h"

namespace {

bool plain(const std::string& name)
{
    return !name.empty() && name[0] != '.' && name.find('/') == std::string::npos &&
           name.find('\\') == std::string::npos;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size)
{
    auto m = ecoat::parse_pack_manifest(std::string_view(reinterpret_cast<const char*>(data), size));
    if (!m) {
        if (m.error().empty()) std::abort();  // every refusal says why
        return 0;
    }
    if (m->slot_count < 1 || m->atlas_pages.empty() || !plain(m->cells)) std::abort();
    for (const auto& p : m->atlas_pages)
        if (!plain(p)) std::abort();
    for (const auto& f : m->files)
        if (!plain(f)) std::abort();
    return 0;
}
