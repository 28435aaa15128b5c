find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
include(GoogleTest)

foreach(name test_problem test_hamiltonian test_grid test_integrator test_flow test_shooting test_collocation test_hybrid test_second_order test_bvp_collocation test_result test_simulate test_controllers test_stop test_abd_lu)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ballbeam_core GTest::gtest_main Threads::Threads)
  target_compile_options(${name} PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endforeach()
# The block LU is private to the core (cpp/src).
target_include_directories(test_abd_lu PRIVATE ${PROJECT_SOURCE_DIR}/cpp/src)
