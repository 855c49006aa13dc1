add_library(ecoat_core STATIC
  # core/: files written whole, logging, textures
  src/core/atomic_file.cpp
  src/core/log.cpp
  src/core/text.cpp
  src/core/texture_file.cpp
  # capture/: photographs in: tables, markers, tiles, calibration, simulated captures, MERL and UTIA
  src/capture/calibrate.cpp
  src/capture/capture_io.cpp
  src/capture/capture_sim.cpp
  src/capture/import_images.cpp
  src/capture/import_merl.cpp
  src/capture/import_table.cpp
  src/capture/import_utia.cpp
  src/capture/markers.cpp
  src/capture/photo_tiles.cpp
  src/capture/plan_match.cpp
  # dataset/: the dataset file and its sampling plans
  src/dataset/dataset.cpp
  src/dataset/plan.cpp
  # models/: the procedural coatings and datasets sampled from them
  src/models/coating_model.cpp
  src/models/physical_model.cpp
  src/models/synth.cpp
  # lookup/: the paper's interpolation, thumbnails, pixel lifetime
  src/lookup/analysis.cpp
  src/lookup/btf.cpp
  src/lookup/lookup.cpp
  src/lookup/reference.cpp
  # fit/: Cycles' closures and Native's flakes fitted to the data
  src/fit/closure_fit.cpp
  src/fit/native_fit.cpp
  # pack/: textures for the shader and the node group
  src/pack/pack.cpp
  src/pack/pack_atlas.cpp
  src/pack/pack_folder.cpp
  src/pack/pack_manifest.cpp
  src/pack/pack_tables.cpp
  # world/: world light through the data
  src/world/world.cpp
)
# osl/ holds ecoat_contract.h, the constants shared with the shader and the add-on.
target_include_directories(ecoat_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/osl
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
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
