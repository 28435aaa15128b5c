# The Python-free core library.
add_library(ballbeam_core STATIC
  src/error.cpp
  src/problem.cpp
  src/hamiltonian.cpp
  src/cvodes.cpp
  src/integrator.cpp
  src/flow.cpp
  src/grid.cpp
  src/solution.cpp
  src/result.cpp
  src/shooting.cpp
  src/shooting_system.cpp
  src/shooting_newton.cpp
  src/shooting_ladder.cpp
  src/shooting_free_time.cpp
  src/second_order.cpp
  src/bvp_collocation.cpp
  src/hybrid.cpp
  src/solve.cpp
  src/collocation.cpp
  src/ipopt_journal.cpp
  src/simulate.cpp
  src/controllers.cpp
  src/stop.cpp
  src/options.cpp
)
target_include_directories(ballbeam_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(ballbeam_core PUBLIC cxx_std_17)
# Products of 8 x 8 blocks coefficient-wise, not by Eigen's GEMM kernel (which counts 8 as
# large): 4-7 % fewer instructions in a solve (docs/design-shooting.md, "The design", item 8).
# Public, so that every translation unit built against the core agrees.
target_compile_definitions(ballbeam_core PUBLIC BALLBEAM_VERSION="${PROJECT_VERSION}"
  EIGEN_CACHEFRIENDLY_PRODUCT_THRESHOLD=16)
target_compile_options(ballbeam_core PRIVATE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>)
target_link_libraries(ballbeam_core
  PUBLIC Eigen3::Eigen ballbeam_sanitize
  PRIVATE Boost::headers SUNDIALS::cvodes SUNDIALS::nvecserial SUNDIALS::sunmatrixdense
          SUNDIALS::sunlinsoldense PkgConfig::IPOPT)

if(BALLBEAM_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE
    bindings/module.cpp
    bindings/bind_problem.cpp
    bindings/bind_grid.cpp
    bindings/bind_shooting.cpp
    bindings/bind_collocation.cpp
    bindings/bind_result.cpp
    bindings/bind_simulate.cpp
    bindings/bind_controllers.cpp
    bindings/pickle_state.cpp
    bindings/bind_stop.cpp
    bindings/bind_options.cpp
  )
  target_link_libraries(_core PRIVATE ballbeam_core)
  install(TARGETS _core DESTINATION ballbeam_cpp)
endif()
