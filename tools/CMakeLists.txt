# Benchmarks in C++, built with the tests (so that they keep compiling) and run by hand.
add_executable(sensitivity_pass sensitivity_pass.cpp)
target_link_libraries(sensitivity_pass PRIVATE ballbeam_core)
target_compile_options(sensitivity_pass PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
