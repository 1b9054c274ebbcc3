# The version the programs report: the project version plus the git revision, taken at build
# time (not configure time) by cmake/WriteVersion.cmake into one generated source file.
find_package(Git QUIET)
set(_behave_version_cpp ${CMAKE_BINARY_DIR}/version/behave_version.cpp)
add_custom_target(behave_version_stamp
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_CURRENT_LIST_DIR}/version.cpp.in -DDST=${_behave_version_cpp}
          -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DVERSION=${PROJECT_VERSION} "-DGIT=${GIT_EXECUTABLE}"
          -P ${CMAKE_CURRENT_LIST_DIR}/WriteVersion.cmake
  BYPRODUCTS ${_behave_version_cpp}
  COMMENT "git revision"
  VERBATIM)
add_library(behave_version STATIC ${_behave_version_cpp})
add_dependencies(behave_version behave_version_stamp)
target_include_directories(behave_version PUBLIC ${CMAKE_CURRENT_LIST_DIR}/include)
set_target_properties(behave_version PROPERTIES POSITION_INDEPENDENT_CODE ON)
