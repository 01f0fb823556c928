# The installed C++ package (docs/architecture.md "The installed package"): `cmake --install`
# puts the public headers, one shared library `liblever.so` and a CMake package config under
# the prefix, so that a consumer writes
#   find_package(lever CONFIG REQUIRED)
#   target_link_libraries(app PRIVATE lever::lever)
# (examples/cpp/). The library is linked from the objects of lever_core, lever_batch, lever_pool
# and lever_app that the build has compiled anyway (position independent), so it costs one link.
# Ceres, toml++, CLI11, Boost and PLplot stay private: Ceres' archive is linked in with its
# symbols hidden (--exclude-libs), no public header includes the others. The public headers
# need Eigen and nlohmann_json, which the config finds (cmake/lever-config.cmake.in).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set_target_properties(lever_batch lever_pool lever_app PROPERTIES POSITION_INDEPENDENT_CODE ON)
add_library(lever_shared SHARED
  $<TARGET_OBJECTS:lever_core> $<TARGET_OBJECTS:lever_batch> $<TARGET_OBJECTS:lever_pool>
  $<TARGET_OBJECTS:lever_app>)
add_library(lever::lever ALIAS lever_shared)
set_target_properties(lever_shared PROPERTIES
  OUTPUT_NAME lever EXPORT_NAME lever
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
target_include_directories(lever_shared PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(lever_shared PUBLIC cxx_std_20)
target_link_libraries(lever_shared
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE lever_ceres CLI11::CLI11 Threads::Threads ${CMAKE_DL_LIBS})
# Every symbol of a static archive linked in (libceres.a) stays inside liblever.so: a consumer
# with its own Ceres gets no clash. No undefined symbol may be left for the consumer to supply.
target_link_options(lever_shared PRIVATE -Wl,--exclude-libs,ALL -Wl,--no-undefined)

install(TARGETS lever_shared EXPORT lever-targets LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
# Public headers only: detail/ holds the layers' private headers, which no public header
# includes (they pull in toml++, Boost.Odeint and fmt).
install(DIRECTORY include/lever DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
  FILES_MATCHING PATTERN "*.hpp" PATTERN "detail" EXCLUDE)

set(LEVER_CMAKE_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/lever)
install(EXPORT lever-targets NAMESPACE lever:: DESTINATION ${LEVER_CMAKE_INSTALL_DIR})
configure_package_config_file(cmake/lever-config.cmake.in ${PROJECT_BINARY_DIR}/lever-config.cmake
  INSTALL_DESTINATION ${LEVER_CMAKE_INSTALL_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/lever-config-version.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/lever-config.cmake ${PROJECT_BINARY_DIR}/lever-config-version.cmake
  DESTINATION ${LEVER_CMAKE_INSTALL_DIR})
