cmake_minimum_required(VERSION 3.25)
project(ipress VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Instrumented learning of gentle button presses")

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(IPRESS_TOP_LEVEL OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(IPRESS_TOP_LEVEL ON)
endif()

option(IPRESS_BUILD_TESTS "Build the GoogleTest suite" ${IPRESS_TOP_LEVEL})
option(IPRESS_BUILD_BENCH "Build the Google Benchmark programs" ${IPRESS_TOP_LEVEL})
option(IPRESS_BUILD_APPS "Build the ipress command-line tool" ON)
option(IPRESS_NATIVE "Compile with -march=native" ON)
option(IPRESS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(IPRESS_FUZZ "Build the libFuzzer targets of tests/fuzz (clang; implies ASan + UBSan)" OFF)
option(IPRESS_TSAN "Build with ThreadSanitizer (clang with libomp; OpenMP through Archer: tests/tsan/README.md)" OFF)
option(BUILD_SHARED_LIBS "Build libipress as a shared library" ON)

include(GNUInstallDirs)
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
include(CMakePackageConfigHelpers)
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(IpressDependencies)
option(IPRESS_REAL_CELL "Build the real cell (UR arm over RTDE, camera, ALSA microphone, serial button)" ${ALSA_FOUND})
if(IPRESS_REAL_CELL AND NOT ALSA_FOUND)
  message(FATAL_ERROR "IPRESS_REAL_CELL needs ALSA (libasound2-dev; scripts/install-deps.sh installs it)")
endif()

# Flags every ipress target shares (library, tools, tests, benchmarks).
add_library(ipress_flags INTERFACE)
target_compile_options(ipress_flags INTERFACE -Wall -Wextra -Wno-unused-parameter)
if(IPRESS_NATIVE)
  target_compile_options(ipress_flags INTERFACE -march=native)
endif()
if(IPRESS_SANITIZE)
  target_compile_options(ipress_flags INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
                                                -fno-sanitize-recover=undefined)
  target_link_options(ipress_flags INTERFACE -fsanitize=address,undefined)
endif()

if(IPRESS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "IPRESS_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++-14 "
                        "-DCMAKE_C_COMPILER=clang-14 (scripts/install-deps.sh installs them with IPRESS_FUZZ=1)")
  endif()
  # Coverage instrumentation for libFuzzer in every ipress object; the fuzzer's main only in the
  # targets (tests/fuzz/CMakeLists.txt). -O1 with line tables: a third of -O2 -g's compile time on
  # this 2-core machine, and still readable ASan stacks.
  target_compile_options(ipress_flags INTERFACE -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                                                -fno-sanitize-recover=undefined -O1 -gline-tables-only)
  target_link_options(ipress_flags INTERFACE -fsanitize=address,undefined)
endif()

if(IPRESS_TSAN)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "IPRESS_TSAN needs clang with libomp (whose Archer tool shows OpenMP's synchronisation to "
                        "TSan): configure with -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14")
  endif()
  target_compile_options(ipress_flags INTERFACE -fsanitize=thread -fno-omit-frame-pointer -O1 -gline-tables-only)
  target_link_options(ipress_flags INTERFACE -fsanitize=thread)
endif()

configure_file(cmake/version.h.in ${PROJECT_BINARY_DIR}/generated/ipress/version.h @ONLY)

add_subdirectory(libipress)
if(IPRESS_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(IPRESS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(IPRESS_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(IPRESS_FUZZ)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()

# ---- install and package export ---------------------------------------------------------------
# Public headers only: the kernels' naive twins (kernels/naive.h) are the tests' and benchmarks'
# references, and the pipeline's stage runner (pipeline/runner.h) is its internal machinery.
install(DIRECTORY libipress/include/ipress DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} PATTERN "naive.h" EXCLUDE PATTERN "runner.h" EXCLUDE)
install(FILES ${PROJECT_BINARY_DIR}/generated/ipress/version.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/ipress)
install(EXPORT ipressTargets NAMESPACE ipress:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ipress)
configure_package_config_file(cmake/ipressConfig.cmake.in
  ${PROJECT_BINARY_DIR}/ipressConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ipress)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/ipressConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/ipressConfig.cmake ${PROJECT_BINARY_DIR}/ipressConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ipress)
# Button types of the simulated cell (found at run time in <prefix>/share/ipress/buttons).
install(DIRECTORY datasets/buttons/ DESTINATION ${CMAKE_INSTALL_DATADIR}/ipress/buttons FILES_MATCHING PATTERN "*.json")
