# Google Benchmark programs: bench/bm_<area>.cpp, each its own executable.
find_package(benchmark REQUIRED)
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bm_*.cpp)
if(NOT IPRESS_REAL_CELL)
  list(FILTER bench_sources EXCLUDE REGEX "/bm_real_cell\\.cpp$")
endif()
foreach(src ${bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ipress::ipress benchmark::benchmark ipress_flags)
  # OpenMP so the reference measurements (plain Eigen products, the FMA peak loop) can use
  # the same threads as the library.
  target_link_libraries(${name} PRIVATE OpenMP::OpenMP_CXX Eigen3::Eigen)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endforeach()

# The real cell's loop timing runs its devices from the tests' fake cell (tests/support).
if(TARGET bm_real_cell)
  target_include_directories(bm_real_cell PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(bm_real_cell PRIVATE ${OpenCV_LIBS})
endif()
