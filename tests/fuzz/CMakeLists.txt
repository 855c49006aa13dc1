# The reader's fuzz target (./run fuzz): only in a build configured with
# -DECOAT_FUZZ=ON and clang (build-fuzz/), never in the normal build.
add_executable(ecoat_dataset_fuzz dataset_fuzz.cpp)
target_link_libraries(ecoat_dataset_fuzz PRIVATE ecoat_core)
target_link_options(ecoat_dataset_fuzz PRIVATE -fsanitize=fuzzer)

# The pack manifest reader's target (ecoat/pack_manifest.h), seeded from
# tests/fuzz/manifest_seeds.
add_executable(ecoat_pack_manifest_fuzz pack_manifest_fuzz.cpp)
target_link_libraries(ecoat_pack_manifest_fuzz PRIVATE ecoat_core)
target_link_options(ecoat_pack_manifest_fuzz PRIVATE -fsanitize=fuzzer)
