cmake_minimum_required(VERSION 3.18...3.31)

# One version source: pyproject.toml. scikit-build-core passes it in; a plain CMake build
# (for ctest) reads it from the file.
if(NOT DEFINED SKBUILD_PROJECT_NAME)
  file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" _version_line
       REGEX "^version *= *\"[^\"]+\"")
  string(REGEX REPLACE "^version *= *\"([^\"]+)\".*" "\\1" SKBUILD_PROJECT_VERSION
                       "${_version_line}")
  set(SKBUILD_PROJECT_NAME ballbeam_cpp)
endif()

project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Under scikit-build-core (SKBUILD is set) build the module and not the tests; a plain CMake
# build is for ctest.
if(SKBUILD)
  set(BALLBEAM_BUILD_PYTHON ON)
  set(BALLBEAM_BUILD_TESTS OFF)
endif()
option(BALLBEAM_BUILD_PYTHON "Build the pybind11 module ballbeam_cpp._core" OFF)
option(BALLBEAM_BUILD_TESTS "Build the C++ tests (ctest)" ${PROJECT_IS_TOP_LEVEL})
option(BALLBEAM_SANITIZE
       "Instrument the core, the module and the tests with AddressSanitizer and UBSan" OFF)

# Sanitizers are a usage requirement of ballbeam_core (cpp/CMakeLists.txt links it PUBLIC), so
# the module and every test executable that link the core are compiled and linked with them
# too. Any undefined behaviour aborts (-fno-sanitize-recover) instead of printing and going on,
# so a finding fails the test that triggered it. float-cast-overflow (a double that does not
# fit the integer it is converted to, NaN included, e.g. a segment count from a huge T) is UB
# but not in GCC's "undefined" group, so it is named; float-divide-by-zero is left out: IEEE
# division by zero is defined and the solvers meet inf on purpose. tools/sanitize.sh builds
# and runs this.
add_library(ballbeam_sanitize INTERFACE)
if(BALLBEAM_SANITIZE)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    message(FATAL_ERROR "BALLBEAM_SANITIZE needs GCC or Clang, not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  set(_ballbeam_sanitize_flags
      -fsanitize=address,undefined,float-cast-overflow -fno-omit-frame-pointer
      -fno-sanitize-recover=undefined,float-cast-overflow)
  target_compile_options(ballbeam_sanitize INTERFACE ${_ballbeam_sanitize_flags})
  target_link_options(ballbeam_sanitize INTERFACE ${_ballbeam_sanitize_flags})
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(SUNDIALS 6.4 CONFIG REQUIRED COMPONENTS cvodes nvecserial sunmatrixdense
             sunlinsoldense)
# Boost.Odeint (header-only) integrates shooting's residual passes (cpp/include/ballbeam/flow.hpp).
find_package(Boost 1.74 CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
# Ipopt 3.11 ships no CMake config on Debian 12; its pkg-config file is the supported way in.
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt>=3.11)

add_subdirectory(cpp)

if(BALLBEAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
  add_subdirectory(tools)
endif()
