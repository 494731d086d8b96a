# libFuzzer targets (IPRESS_FUZZ=ON, clang only; the whole build then carries ASan + UBSan and
# libFuzzer's coverage instrumentation). One executable per fuzz_<reader>.cpp, the seed generator
# fuzz_make_seeds, and a `fuzz_smoke` test per target that runs it for IPRESS_FUZZ_SECONDS (20)
# on its corpora. tests/fuzz/README.md says how to run them for longer.
set(IPRESS_FUZZ_SECONDS 20 CACHE STRING "Seconds each fuzz target runs in ctest")

add_library(ipress_fuzz_support STATIC fuzz_support.cpp)
target_link_libraries(ipress_fuzz_support PUBLIC ipress::ipress ipress_flags)

add_executable(fuzz_make_seeds make_seeds.cpp)
target_include_directories(fuzz_make_seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(fuzz_make_seeds PRIVATE ipress::ipress ipress_flags)
set(seeds_dir ${CMAKE_CURRENT_BINARY_DIR}/seeds)
add_custom_command(OUTPUT ${seeds_dir}/.stamp
  COMMAND fuzz_make_seeds ${seeds_dir}
  COMMAND ${CMAKE_COMMAND} -E touch ${seeds_dir}/.stamp
  DEPENDS fuzz_make_seeds
  COMMENT "Writing the fuzz targets' seed corpora")
add_custom_target(fuzz_seeds ALL DEPENDS ${seeds_dir}/.stamp)

file(GLOB fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
list(REMOVE_ITEM fuzz_sources ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_support.cpp)
foreach(src ${fuzz_sources})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX REPLACE "^fuzz_" "" target ${name})
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ipress_fuzz_support)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  if(target STREQUAL "dataset_schema")  # edits valid seed files through libhdf5
    target_link_libraries(${name} PRIVATE HDF5::HDF5)
    target_compile_definitions(${name} PRIVATE IPRESS_FUZZ_SEEDS_DIR="${seeds_dir}")
    add_dependencies(${name} fuzz_seeds)
  endif()
  # Corpora: the writable one in the build tree first, then the committed text seeds and the
  # generated binary ones (whichever exist).
  set(work ${CMAKE_CURRENT_BINARY_DIR}/corpus/${target})
  file(MAKE_DIRECTORY ${work})
  set(dirs ${work})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target})
    list(APPEND dirs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target})
  endif()
  if(target STREQUAL "button")
    list(APPEND dirs ${PROJECT_SOURCE_DIR}/datasets/buttons)  # the shipped button types
  endif()
  file(MAKE_DIRECTORY ${seeds_dir}/${target})
  list(APPEND dirs ${seeds_dir}/${target})
  add_test(NAME fuzz_smoke_${target}
    COMMAND ${name} -max_total_time=${IPRESS_FUZZ_SECONDS} -rss_limit_mb=2048 -timeout=10
            -print_final_stats=1 ${dirs})
  # allocator_may_return_null: an impossible malloc inside libhdf5 (a size read from a corrupt
  # file) fails as it does without ASan, and the library reports the error; one of ours still
  # ends in std::bad_alloc or an ipress::Error not naming the input, which the targets report.
  set_tests_properties(fuzz_smoke_${target} PROPERTIES LABELS fuzz TIMEOUT 600
    ENVIRONMENT "OMP_NUM_THREADS=1;OMP_WAIT_POLICY=PASSIVE;IPRESS_BUTTONS_DIR=${PROJECT_SOURCE_DIR}/datasets/buttons;ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1;LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp;UBSAN_OPTIONS=print_stacktrace=1")
endforeach()
