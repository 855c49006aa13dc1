// The pack manifest reader (ecoat/pack_manifest.h): a real manifest is
// accepted; tampered values are refused with a reason, never followed.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "ecoat/pack_manifest.h"

namespace {

using nlohmann::json;

json seed()
{
    std::ifstream in(std::string(ECOAT_SOURCE_DIR) + "/tests/fuzz/manifest_seeds/vmp_pack.json");
    std::stringstream text;
    text << in.rdbuf();
    return json::parse(text.str());
}

std::string refusal(const json& j)
{
    auto m = ecoat::parse_pack_manifest(j.dump());
    return m ? "" : m.error();
}

TEST(PackManifest, ARealManifestIsAccepted)
{
    auto m = ecoat::parse_pack_manifest(seed().dump());
    ASSERT_TRUE(m) << m.error();
    EXPECT_EQ(m->cells, "ecoat_cells.exr");
    EXPECT_FALSE(m->files.empty());
}

TEST(PackManifest, TamperedValuesAreRefused)
{
    json j = seed();
    j["shader_inputs"]["atlas0"] = "/etc/passwd";
    EXPECT_NE(refusal(j).find("plain file name"), std::string::npos);
    j = seed();
    j["shader_file_inputs"].erase(1);  // a text input no longer listed as a file
    EXPECT_NE(refusal(j).find("not a finite number"), std::string::npos);
    j = seed();
    j["slot_count"] = nullptr;
    EXPECT_NE(refusal(j).find("slot count"), std::string::npos);
    j = seed();
    j["cells"] = "../cells.exr";
    EXPECT_NE(refusal(j), "");
    j = seed();
    j["native"]["coat_ior"] = "1.5";
    EXPECT_NE(refusal(j), "");
    j = seed();
    j["files"]["ecoat_cells.exr"]["sha1"] = 7;
    EXPECT_NE(refusal(j), "");
}

TEST(PackManifest, MalformedTextGivesAMessage)
{
    const std::string texts[] = {"", "[", "null", "{\"format_version\": 1e999}", std::string(100000, '[')};
    for (const std::string& text : texts) {
        auto m = ecoat::parse_pack_manifest(text);
        EXPECT_FALSE(m);
        EXPECT_FALSE(m.error().empty());
    }
}

}  // namespace
