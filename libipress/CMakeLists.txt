# All library sources live under src/, mirroring include/ipress/. New files are picked up
# automatically (CONFIGURE_DEPENDS), so adding a source never means editing this list.
file(GLOB_RECURSE IPRESS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB_RECURSE IPRESS_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/include/ipress/*.h)

# The commit the library is built from (version.h: build_commit()), refreshed at every build.
add_custom_target(ipress_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${PROJECT_BINARY_DIR}/generated/ipress/commit.h
          -P ${PROJECT_SOURCE_DIR}/cmake/ipress_commit.cmake
  BYPRODUCTS ${PROJECT_BINARY_DIR}/generated/ipress/commit.h
  COMMENT "" VERBATIM)

add_library(ipress ${IPRESS_SOURCES} ${IPRESS_HEADERS})
add_dependencies(ipress ipress_commit)
add_library(ipress::ipress ALIAS ipress)
set_target_properties(ipress PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
                                        POSITION_INDEPENDENT_CODE ON)
target_include_directories(ipress PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(ipress PUBLIC cxx_std_17)
target_link_libraries(ipress
  PUBLIC Eigen3::Eigen
  PRIVATE $<BUILD_INTERFACE:ipress_flags> OpenMP::OpenMP_CXX HDF5::HDF5 ${OpenCV_LIBS} nlohmann_json::nlohmann_json
          Boost::headers mujoco::mujoco PkgConfig::OSMESA PkgConfig::SOXR PkgConfig::SNDFILE)
target_compile_definitions(ipress PRIVATE IPRESS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

install(TARGETS ipress EXPORT ipressTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
