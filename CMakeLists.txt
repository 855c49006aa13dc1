cmake_minimum_required(VERSION 3.20)
project(ecoat VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(ECOAT_BUILD_TESTS "Build the GoogleTest suite" ON)
# CI builds with warnings as errors (./run reads ECOAT_WERROR); the code is
# clean under these warnings, and stays so.
option(ECOAT_WERROR "Treat compiler warnings as errors" OFF)
function(ecoat_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wshadow -Wconversion $<$<BOOL:${ECOAT_WERROR}>:-Werror>)
endfunction()
# The reader's libFuzzer target, with AddressSanitizer and UBSan over the whole
# library; needs clang; configured by `./run fuzz` in its own build-fuzz/.
option(ECOAT_FUZZ "Build the fuzz target (clang, sanitizers) instead of the tests and samples" OFF)
if(ECOAT_FUZZ)
  set(ECOAT_BUILD_TESTS OFF)
  add_compile_options(-g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fsanitize=fuzzer-no-link)
  add_link_options(-fsanitize=address,undefined)
endif()

# Debian's OpenImageIO CMake package names an OpenCV include folder that only
# exists with libopencv-dev installed; its pkg-config file has no such tie.
find_package(PkgConfig REQUIRED)
# The extension's build (tools/package.py) takes OpenImageIO from its wheel,
# which carries no format or codec ecoat does not use (cmake/oiio_wheel.cmake).
set(ECOAT_OIIO_WHEEL "" CACHE PATH "The unpacked openimageio wheel; empty: the system's OpenImageIO")
if(ECOAT_OIIO_WHEEL)
  include(cmake/oiio_wheel.cmake)
else()
  pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
  add_library(ecoat::oiio ALIAS PkgConfig::OIIO)
endif()
# OpenColorIO converts captured photographs to linear Rec.709 (plugin/src/capture/capture_io.cpp).
pkg_check_modules(OCIO REQUIRED IMPORTED_TARGET OpenColorIO)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)

add_subdirectory(plugin)
# OpenColorIO converts captured photographs to linear Rec.709 (plugin/src/capture/capture_io.cpp).
target_link_libraries(ecoat_core PRIVATE PkgConfig::OCIO)

if(ECOAT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
if(ECOAT_FUZZ)
  add_subdirectory(tests/fuzz)
  return()  # no sample coatings: the sanitized ecoat would make them slowly
endif()

# Sample coatings for the add-on's library, made by the build (not committed):
# two of the paper's coatings, bivariate isotropic, 32 px tiles.
set(ECOAT_SAMPLE_DIR ${CMAKE_BINARY_DIR}/samples)
set(ECOAT_SAMPLES "")
foreach(preset utp polychromatic)
  set(sample ${ECOAT_SAMPLE_DIR}/${preset}.exr)
  add_custom_command(
    OUTPUT ${sample}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${ECOAT_SAMPLE_DIR}
    COMMAND $<TARGET_FILE:ecoat> --log-level warning synth --preset ${preset}
            --representation bivariate-isotropic --tile-size 32 --seed 1 --out ${sample}
    DEPENDS ecoat
    COMMENT "Sample coating ${preset}")
  list(APPEND ECOAT_SAMPLES ${sample})
endforeach()
add_custom_target(samples ALL DEPENDS ${ECOAT_SAMPLES})

# install(): the tree of the Blender extension (./run package zips it).
include(cmake/extension.cmake)
