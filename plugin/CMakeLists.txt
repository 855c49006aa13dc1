add_library(ecoat_core STATIC
  src/analysis.cpp
  src/btf.cpp
  src/capture_io.cpp
  src/capture_sim.cpp
  src/import_images.cpp
  src/import_merl.cpp
  src/log.cpp
  src/plan.cpp
  src/coating_model.cpp
  src/dataset.cpp
  src/lookup.cpp
  src/pack.cpp
  src/physical_model.cpp
  src/reference.cpp
)
target_include_directories(ecoat_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ecoat_core PUBLIC nlohmann_json::nlohmann_json PRIVATE PkgConfig::OIIO Threads::Threads)
target_compile_options(ecoat_core PRIVATE -Wall -Wextra)
set_target_properties(ecoat_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_executable(ecoat cli/main.cpp cli/command.cpp cli/import_commands.cpp)
target_link_libraries(ecoat PRIVATE ecoat_core CLI11::CLI11)
# `ecoat report` runs plugin/report/fidelity_report.py with the project's .venv.
target_compile_definitions(ecoat PRIVATE ECOAT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(ecoat PRIVATE -Wall -Wextra)

add_executable(ecoat_bench bench/bench.cpp)
target_link_libraries(ecoat_bench PRIVATE ecoat_core PkgConfig::OIIO)
target_compile_options(ecoat_bench PRIVATE -Wall -Wextra)
