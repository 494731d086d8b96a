# libipress is built as layers, lowest first (DESIGN.md section 2, docs/ARCHITECTURE.md). Each layer
# is a library target made of its folders (include/ipress/<folder>/*.h, src/<folder>/*), linking
# only the layers it USES and privately the third-party libraries its sources need (LIBS). The
# table below is the one place the graph is written: the targets are made from it, and the
# `layering` test (cmake/check_layers.cmake) fails on any #include "ipress/<folder>/..." that
# reaches a layer not below the including file's.
#
# The real cell (real/: UR arm over RTDE, camera, ALSA microphone, serial button) is built when
# IPRESS_REAL_CELL is ON (the default when ALSA is found); otherwise its row stays in the graph
# for the layering check, but no target is made and nothing links it.
#
#   layer    | folders       | uses          | third-party, private
set(IPRESS_LAYER_TABLE
  "base       | base          |               | OpenMP::OpenMP_CXX Boost::headers"
  "tensor     | core kernels  | base          | OpenMP::OpenMP_CXX Eigen3::Eigen"
  "nn         | nn optim io   | tensor        | OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json"
  "signal     | audio vision  | tensor        | OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json OpenCV PkgConfig::SOXR PkgConfig::SNDFILE"
  "data       | data cell     | nn signal     | HDF5::HDF5 nlohmann_json::nlohmann_json OpenCV"
  "sim        | sim           | data          | mujoco::mujoco PkgConfig::OSMESA nlohmann_json::nlohmann_json"
  "real       | real          | data          | ALSA::ALSA OpenCV nlohmann_json::nlohmann_json Threads::Threads"
  "models     | ast diffusion | data          | OpenMP::OpenMP_CXX Eigen3::Eigen nlohmann_json::nlohmann_json"
  "runs       | runs eval     | sim real models | nlohmann_json::nlohmann_json"
  "pipeline   | pipeline      | runs          | nlohmann_json::nlohmann_json")

# The commit the library is built from (version.h: build_commit()), refreshed at every build.
add_custom_target(ipress_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${PROJECT_BINARY_DIR}/generated/ipress/commit.h
          -P ${PROJECT_SOURCE_DIR}/cmake/ipress_commit.cmake
  BYPRODUCTS ${PROJECT_BINARY_DIR}/generated/ipress/commit.h
  COMMENT "" VERBATIM)

set(IPRESS_LAYERS "")
set(IPRESS_LAYER_GRAPH "")  # "layer:folder,folder:use,use" lines for cmake/check_layers.cmake
foreach(row IN LISTS IPRESS_LAYER_TABLE)
  string(REPLACE "|" ";" cols "${row}")
  set(fields "")
  foreach(col IN LISTS cols)
    string(STRIP "${col}" col)
    string(REGEX REPLACE " +" "," col "${col}")
    list(APPEND fields "${col}")
  endforeach()
  list(GET fields 0 layer)
  list(GET fields 1 folders)
  list(GET fields 2 uses)
  list(GET fields 3 libs)
  string(REPLACE "," ";" folders "${folders}")
  string(REPLACE "," ";" uses "${uses}")
  string(REPLACE "," ";" libs "${libs}")
  list(TRANSFORM libs REPLACE "^OpenCV$" "${OpenCV_LIBS}")
  foreach(use IN LISTS uses)
    if(NOT use IN_LIST IPRESS_LAYERS AND NOT use IN_LIST IPRESS_SKIPPED_LAYERS)
      message(FATAL_ERROR "libipress layer ${layer} uses ${use}, which is not a layer below it")
    endif()
  endforeach()
  list(JOIN folders "," folder_csv)
  list(JOIN uses "," use_csv)
  if(layer STREQUAL "real" AND NOT IPRESS_REAL_CELL)
    list(APPEND IPRESS_SKIPPED_LAYERS ${layer})
    string(APPEND IPRESS_LAYER_GRAPH "${layer}:${folder_csv}:${use_csv}\n")
    continue()
  endif()
  if(IPRESS_SKIPPED_LAYERS)
    list(REMOVE_ITEM uses ${IPRESS_SKIPPED_LAYERS})
  endif()

  set(sources "")
  foreach(folder IN LISTS folders)
    file(GLOB folder_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/${folder}/*.cpp
                                               ${CMAKE_CURRENT_SOURCE_DIR}/src/${folder}/*.h
                                               ${CMAKE_CURRENT_SOURCE_DIR}/include/ipress/${folder}/*.h)
    list(APPEND sources ${folder_sources})
  endforeach()
  set(target ipress_${layer})
  add_library(${target} ${sources})
  add_library(ipress::${layer} ALIAS ${target})
  set_target_properties(${target} PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
                                             POSITION_INDEPENDENT_CODE ON EXPORT_NAME ${layer})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_features(${target} PUBLIC cxx_std_17)
  foreach(use IN LISTS uses)
    target_link_libraries(${target} PUBLIC ipress_${use})
  endforeach()
  target_link_libraries(${target} PRIVATE $<BUILD_INTERFACE:ipress_flags> ${libs})
  # A shared layer must resolve every symbol from the layers below it: a call that reaches up
  # fails to link (sanitizer builds leave their runtime's symbols to the executable).
  if(BUILD_SHARED_LIBS AND NOT IPRESS_SANITIZE AND NOT IPRESS_FUZZ AND NOT IPRESS_TSAN)
    target_link_options(${target} PRIVATE -Wl,--no-undefined)
  endif()
  list(APPEND IPRESS_LAYERS ${layer})
  string(APPEND IPRESS_LAYER_GRAPH "${layer}:${folder_csv}:${use_csv}\n")
endforeach()

add_dependencies(ipress_base ipress_commit)
# MPI, private to base/dist.cpp (the one file that includes <mpi.h>).
if(IPRESS_MPI)
  target_link_libraries(ipress_base PRIVATE MPI::MPI_C)
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/base/dist.cpp PROPERTIES COMPILE_DEFINITIONS IPRESS_HAVE_MPI=1)
endif()
# base/option_table.h, a public header, is written with nlohmann::json (header-only).
target_link_libraries(ipress_base PUBLIC nlohmann_json::nlohmann_json)
target_compile_definitions(ipress_sim PRIVATE IPRESS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Code above the real cell (runs, apps, tests) asks IPRESS_HAVE_REAL_CELL whether it was built.
if(IPRESS_REAL_CELL)
  target_compile_definitions(ipress_runs PUBLIC IPRESS_HAVE_REAL_CELL=1)
endif()
file(WRITE ${PROJECT_BINARY_DIR}/generated/layers.txt "${IPRESS_LAYER_GRAPH}")
set(IPRESS_LAYER_GRAPH_FILE ${PROJECT_BINARY_DIR}/generated/layers.txt PARENT_SCOPE)

# The one target consumers link: every layer.
add_library(ipress INTERFACE)
add_library(ipress::ipress ALIAS ipress)
foreach(layer IN LISTS IPRESS_LAYERS)
  target_link_libraries(ipress INTERFACE ipress_${layer})
endforeach()

list(TRANSFORM IPRESS_LAYERS PREPEND ipress_ OUTPUT_VARIABLE IPRESS_LAYER_TARGETS)
install(TARGETS ipress ${IPRESS_LAYER_TARGETS} EXPORT ipressTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
