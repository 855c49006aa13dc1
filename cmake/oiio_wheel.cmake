# OpenImageIO from the project's own Python wheel (PyPI `openimageio`), for the
# extension's build (tools/package.py configures it; docs/packaging.md says why).
#
# The wheel's libOpenImageIO is self-contained: OpenEXR, libpng, libtiff,
# libjpeg and OpenColorIO are linked into it with hidden, renamespaced symbols,
# and it needs only zlib and the C/C++ runtime, where Debian's package drags in
# every format and its codecs (OpenVDB, GDAL, ffmpeg, ICU: 300 MB). The wheel
# has no headers: they come from the same release's source distribution
# (ECOAT_OIIO_SOURCE), the one generated header (oiioversion.h) made here as
# OpenImageIO's own CMake makes it, and fmt's headers, which OpenImageIO copies
# into its include tree at build time, from the system's fmt (>= 9, header-only).
#
#   ECOAT_OIIO_WHEEL   the unpacked wheel (holds OpenImageIO/lib/libOpenImageIO.so.X.Y.Z)
#   ECOAT_OIIO_SOURCE  the unpacked source distribution of the same version
#
# Defines the imported target ecoat::oiio.

set(ECOAT_OIIO_WHEEL "" CACHE PATH "The unpacked openimageio wheel (tools/package.py)")
set(ECOAT_OIIO_SOURCE "" CACHE PATH "The unpacked openimageio source distribution of the same version")

file(GLOB _oiio_libs "${ECOAT_OIIO_WHEEL}/OpenImageIO/lib/libOpenImageIO.so.*")
file(GLOB _oiio_util_libs "${ECOAT_OIIO_WHEEL}/OpenImageIO/lib/libOpenImageIO_Util.so.*")
if(NOT _oiio_libs OR NOT _oiio_util_libs)
  message(FATAL_ERROR "ECOAT_OIIO_WHEEL='${ECOAT_OIIO_WHEEL}' holds no OpenImageIO/lib/libOpenImageIO*.so.*")
endif()
list(GET _oiio_libs 0 _oiio_lib)
list(GET _oiio_util_libs 0 _oiio_util_lib)
string(REGEX MATCH "[0-9]+\\.[0-9]+\\.[0-9]+$" _oiio_version "${_oiio_lib}")
string(REPLACE "." ";" _oiio_parts "${_oiio_version}")
list(GET _oiio_parts 0 _oiio_major)
list(GET _oiio_parts 1 _oiio_minor)
list(GET _oiio_parts 2 _oiio_patch)

set(_oiio_src_include "${ECOAT_OIIO_SOURCE}/src/include/OpenImageIO")
if(NOT EXISTS "${_oiio_src_include}/oiioversion.h.in")
  message(FATAL_ERROR "ECOAT_OIIO_SOURCE='${ECOAT_OIIO_SOURCE}' has no src/include/OpenImageIO/oiioversion.h.in")
endif()
file(STRINGS "${ECOAT_OIIO_SOURCE}/CMakeLists.txt" _oiio_src_version REGEX "^set \\(OpenImageIO_VERSION \"")
if(NOT _oiio_src_version MATCHES "\"${_oiio_major}\\.${_oiio_minor}\\.${_oiio_patch}[.\"]")
  message(FATAL_ERROR "the OpenImageIO source (${_oiio_src_version}) is not the wheel's version ${_oiio_version}")
endif()

find_package(fmt 9 REQUIRED)
find_package(Imath REQUIRED)
get_target_property(_fmt_include fmt::fmt-header-only INTERFACE_INCLUDE_DIRECTORIES)

# The include tree OpenImageIO's install would lay out.
set(_oiio_include "${CMAKE_BINARY_DIR}/oiio/include")
file(
  COPY "${_oiio_src_include}/"
  DESTINATION "${_oiio_include}/OpenImageIO"
  PATTERN "*.in" EXCLUDE)
file(
  COPY "${_fmt_include}/fmt/"
  DESTINATION "${_oiio_include}/OpenImageIO/detail/fmt"
  FILES_MATCHING
  PATTERN "*.h")
# oiioversion.h as OpenImageIO's CMakeLists configures it (default namespaces,
# header-only fmt, C++17: the wheel's settings).
set(PROJECT_VERSION_MAJOR ${_oiio_major})
set(PROJECT_VERSION_MINOR ${_oiio_minor})
set(PROJECT_VERSION_PATCH ${_oiio_patch})
set(PROJECT_VERSION_TWEAK 0)
set(PROJECT_VERSION_RELEASE_TYPE "")
set(PROJ_NAMESPACE OpenImageIO)
set(PROJ_VERSION_NAMESPACE "v${_oiio_major}_${_oiio_minor}")
set(OIIO_USE_COMPILED_FMT_VALUE 0)
set(OIIO_TBB 0)
set(_ecoat_cxx_standard ${CMAKE_CXX_STANDARD})
set(CMAKE_CXX_STANDARD 17)
configure_file("${_oiio_src_include}/oiioversion.h.in" "${_oiio_include}/OpenImageIO/oiioversion.h" @ONLY)
set(CMAKE_CXX_STANDARD ${_ecoat_cxx_standard})

add_library(ecoat_oiio_util SHARED IMPORTED GLOBAL)
set_target_properties(ecoat_oiio_util PROPERTIES IMPORTED_LOCATION "${_oiio_util_lib}")
add_library(ecoat_oiio SHARED IMPORTED GLOBAL)
set_target_properties(
  ecoat_oiio PROPERTIES IMPORTED_LOCATION "${_oiio_lib}" INTERFACE_INCLUDE_DIRECTORIES "${_oiio_include}"
                        INTERFACE_LINK_LIBRARIES "ecoat_oiio_util;Imath::Imath")
add_library(ecoat::oiio ALIAS ecoat_oiio)
message(STATUS "OpenImageIO ${_oiio_version} from the wheel in ${ECOAT_OIIO_WHEEL}")
