# The install tree is the Blender extension: `cmake --install build --prefix DIR`
# lays out DIR as the add-on's own folder, which `./run package` zips with
# Blender's extension tooling (tools/package.py).
#
#   DIR/__init__.py ...      the add-on (addon/ecoat), blender_manifest.toml included
#   DIR/bin/ecoat            the command line (ecoat.exe on Windows)
#   DIR/lib/                 the shared libraries it needs that a plain system lacks (Linux)
#   DIR/osl/                 the shader and the headers it includes (ecoat_contract.h)
#   DIR/samples/             the sample coatings of the library (made by the build)
#
# The add-on looks in these folders first (addon/ecoat/paths.py) and in the
# repository only as a development fallback.

# Without a prefix of its own, the install lays out build/extension (never
# /usr/local: the tree is an add-on's folder, not a system install).
if(CMAKE_INSTALL_PREFIX_INITIALIZED_TO_DEFAULT)
  set(CMAKE_INSTALL_PREFIX "${CMAKE_BINARY_DIR}/extension" CACHE PATH "The extension's folder" FORCE)
endif()

option(ECOAT_BUNDLE_RUNTIME "Install the non-system shared libraries ecoat links beside it (lib/)" ON)

if(UNIX AND NOT APPLE)
  # DT_RPATH, not DT_RUNPATH: the loader uses an executable's RPATH for the
  # libraries its libraries need too (RUNPATH only for its own), and the
  # bundled libraries come without RPATHs of their own.
  set_target_properties(ecoat PROPERTIES INSTALL_RPATH "$ORIGIN/../lib")
  target_link_options(ecoat PRIVATE "LINKER:--disable-new-dtags")
elseif(APPLE)
  set_target_properties(ecoat PROPERTIES INSTALL_RPATH "@executable_path/../lib")
endif()

install(TARGETS ecoat RUNTIME DESTINATION bin)
install(
  DIRECTORY ${PROJECT_SOURCE_DIR}/osl/
  DESTINATION osl
  FILES_MATCHING
  PATTERN "*.osl"
  PATTERN "*.h")
install(FILES ${ECOAT_SAMPLES} DESTINATION samples)
install(
  DIRECTORY ${PROJECT_SOURCE_DIR}/addon/ecoat/
  DESTINATION .
  PATTERN "__pycache__" EXCLUDE
  PATTERN "*.pyc" EXCLUDE)

if(ECOAT_BUNDLE_RUNTIME AND UNIX AND NOT APPLE)
  # Every shared library the binary loads, found as the loader finds it,
  # except the C/C++ runtime that every Linux with Blender has (glibc, libm,
  # libstdc++, libgcc_s, the loader itself). Each is copied as a plain file
  # under its soname: extension archives keep no symbolic links.
  install(
    CODE [[
    file(GET_RUNTIME_DEPENDENCIES
      EXECUTABLES "$<TARGET_FILE:ecoat>"
      RESOLVED_DEPENDENCIES_VAR ecoat_deps
      UNRESOLVED_DEPENDENCIES_VAR ecoat_missing
      PRE_EXCLUDE_REGEXES
        "^ld-linux" "^linux-vdso" "^libc\\.so" "^libm\\.so" "^libmvec\\.so" "^libdl\\.so"
        "^libpthread\\.so" "^librt\\.so" "^libresolv\\.so" "^libutil\\.so"
        "^libstdc\\+\\+\\.so" "^libgcc_s\\.so")
    if(ecoat_missing)
      message(FATAL_ERROR "ecoat links libraries that were not found: ${ecoat_missing}")
    endif()
    set(ecoat_lib "$ENV{DESTDIR}${CMAKE_INSTALL_PREFIX}/lib")
    file(MAKE_DIRECTORY "${ecoat_lib}")
    list(LENGTH ecoat_deps ecoat_count)
    message(STATUS "Bundling ${ecoat_count} shared libraries into ${ecoat_lib}")
    foreach(dep IN LISTS ecoat_deps)
      get_filename_component(name "${dep}" NAME)
      file(REAL_PATH "${dep}" real)
      file(COPY_FILE "${real}" "${ecoat_lib}/${name}" ONLY_IF_DIFFERENT)
    endforeach()
  ]])
endif()
