// ecoat/contract.h — the constants shared with the OSL shader and the add-on,
// as C++ names. Their values come from osl/ecoat_contract.h, the one source.
#pragma once

#include <array>

#include "ecoat_contract.h"

namespace ecoat {

inline constexpr int kPackFormatVersion = ECOAT_PACK_FORMAT_VERSION;
inline constexpr int kMaxAtlasPages = ECOAT_MAX_ATLAS_PAGES;
inline constexpr int kDefaultPageSize = ECOAT_DEFAULT_PAGE_SIZE;
inline constexpr int kMaxLights = ECOAT_MAX_LIGHTS;
inline constexpr int kWorldTableSide = ECOAT_WORLD_TABLE_SIDE;
inline constexpr int kAtlasGutter = ECOAT_ATLAS_GUTTER;

inline constexpr int kBtfDirections = ECOAT_BTF_DIRECTIONS;
inline constexpr double kBtfRingStepDeg = ECOAT_BTF_RING_STEP_DEG;
inline constexpr std::array<int, ECOAT_BTF_RINGS> kBtfRingAzimuths = ECOAT_BTF_RING_AZIMUTHS;

static_assert(
    [] {
        int n = 0;
        for (int a : kBtfRingAzimuths) n += a;
        return n;
    }() == kBtfDirections,
    "the BTF rings' azimuths must add up to its directions");

}  // namespace ecoat
