# One GoogleTest executable per test file: tests/unit/<area>_<name>_test.cpp,
# tests/golden/*_test.cpp (against PyTorch/torchaudio/scipy fixtures in tests/fixtures/) and
# tests/integration/*_test.cpp (drive the ipress tool end to end).
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(ipress_test_support INTERFACE)
target_include_directories(ipress_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
# (HDF5's C API too: tests that write files ipress's own writer cannot, such as corrupt ones)
target_link_libraries(ipress_test_support INTERFACE ipress::ipress GTest::gtest_main ipress_flags HDF5::HDF5)
target_compile_definitions(ipress_test_support INTERFACE
  IPRESS_FIXTURES_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures"
  IPRESS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  IPRESS_BINARY="$<TARGET_FILE:ipress_cli>")

foreach(kind unit golden integration)
  file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${kind}/*_test.cpp)
  if(NOT IPRESS_REAL_CELL)  # the real cell's tests (real_*_test.cpp) need its layer
    list(FILTER test_sources EXCLUDE REGEX "/real_[a-z0-9_]*_test\\.cpp$")
  endif()
  foreach(src ${test_sources})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE ipress_test_support)
    if(kind STREQUAL "integration")
      add_dependencies(${name} ipress_cli)
    endif()
    gtest_discover_tests(${name} PROPERTIES LABELS ${kind} ENVIRONMENT OMP_WAIT_POLICY=PASSIVE
                         DISCOVERY_TIMEOUT 60 WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  endforeach()
endforeach()

# The real cell's tests write their videos with OpenCV itself (support/fake_real_cell.h).
foreach(t real_camera_test real_real_cell_test real_cell_cli_test)
  if(TARGET ${t})
    target_link_libraries(${t} PRIVATE ${OpenCV_LIBS})
  endif()
endforeach()

# The package as another project sees it: install to a temporary prefix, build a consumer
# against find_package(ipress), run it.
add_test(NAME consumer_find_package
  COMMAND ${CMAKE_COMMAND} -DIPRESS_BUILD_DIR=${PROJECT_BINARY_DIR}
          -DCONSUMER_SOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
          -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer_work
          -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer.cmake)
set_tests_properties(consumer_find_package PROPERTIES LABELS integration TIMEOUT 600)

# The layer graph (libipress/CMakeLists.txt's table): no include reaches up; and the check itself
# reports a fixture tree's upward and sideways edges (and only those).
add_test(NAME layering
  COMMAND ${CMAKE_COMMAND} -DGRAPH=${IPRESS_LAYER_GRAPH_FILE} -DROOT=${PROJECT_SOURCE_DIR}
          -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake)
add_test(NAME layering_reports_violations
  COMMAND ${CMAKE_COMMAND} -DGRAPH=${IPRESS_LAYER_GRAPH_FILE} -DROOT=${CMAKE_CURRENT_SOURCE_DIR}/layering/reach_up
          -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake)
set_tests_properties(layering PROPERTIES LABELS unit)
set_tests_properties(layering_reports_violations PROPERTIES LABELS unit WILL_FAIL TRUE)
add_test(NAME layering_names_violations
  COMMAND ${CMAKE_COMMAND} -DGRAPH=${IPRESS_LAYER_GRAPH_FILE} -DROOT=${CMAKE_CURRENT_SOURCE_DIR}/layering/reach_up
          -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake)
set_tests_properties(layering_names_violations PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION
  "nn/sideways.h:3: nn -> signal.*src/data/reach_up.cpp:4: data -> sim.*2 include edge")
