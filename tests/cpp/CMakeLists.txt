find_package(GTest REQUIRED)
find_package(Imath CONFIG REQUIRED)
include(GoogleTest)

add_executable(ecoat_tests
  angles_test.cpp
  atomic_file_test.cpp
  btf_test.cpp
  import_test.cpp
  plan_test.cpp
  closure_fit_test.cpp
  coating_model_test.cpp
  dataset_test.cpp
  lookup_test.cpp
  pack_test.cpp
  pack_manifest_test.cpp
  native_fit_test.cpp
  world_test.cpp
  physical_model_test.cpp
)
target_link_libraries(ecoat_tests PRIVATE ecoat_core ecoat::oiio Threads::Threads GTest::gtest GTest::gtest_main Imath::Imath)
ecoat_warnings(ecoat_tests)
target_compile_definitions(ecoat_tests PRIVATE ECOAT_TEST_TMP="${CMAKE_BINARY_DIR}/test-tmp" ECOAT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(ecoat_tests DISCOVERY_TIMEOUT 60)
