add_library(ecoat_core STATIC
  src/analysis.cpp
  src/atomic_file.cpp
  src/btf.cpp
  src/calibrate.cpp
  src/capture_io.cpp
  src/capture_sim.cpp
  src/import_images.cpp
  src/import_merl.cpp
  src/import_table.cpp
  src/import_utia.cpp
  src/log.cpp
  src/markers.cpp
  src/photo_tiles.cpp
  src/plan.cpp
  src/closure_fit.cpp
  src/coating_model.cpp
  src/dataset.cpp
  src/lookup.cpp
  src/native_fit.cpp
  src/pack.cpp
  src/pack_atlas.cpp
  src/pack_folder.cpp
  src/pack_manifest.cpp
  src/pack_tables.cpp
  src/physical_model.cpp
  src/plan_match.cpp
  src/reference.cpp
  src/synth.cpp
  src/texture_file.cpp
  src/world.cpp
)
# osl/ holds ecoat_contract.h, the constants shared with the shader and the add-on.
target_include_directories(ecoat_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/osl)
target_link_libraries(ecoat_core PUBLIC nlohmann_json::nlohmann_json PRIVATE ecoat::oiio Threads::Threads)
ecoat_warnings(ecoat_core)
set_target_properties(ecoat_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_executable(ecoat
  cli/main.cpp
  cli/command.cpp
  cli/options.cpp
  cli/outputs.cpp
  cli/dataset_commands.cpp
  cli/analysis_commands.cpp
  cli/import_commands.cpp
  cli/world_command.cpp
)
# ecoat::oiio: the CLI includes OpenImageIO's headers too, those of the
# OpenImageIO it links (the wheel's in the extension's build).
target_link_libraries(ecoat PRIVATE ecoat_core ecoat::oiio CLI11::CLI11)
target_compile_definitions(ecoat PRIVATE ECOAT_VERSION="${PROJECT_VERSION}")
ecoat_warnings(ecoat)

add_executable(ecoat_bench bench/bench.cpp)
target_link_libraries(ecoat_bench PRIVATE ecoat_core ecoat::oiio)
ecoat_warnings(ecoat_bench)
