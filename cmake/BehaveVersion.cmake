# The version the programs report: the project version plus the git revision at configure time.
set(BEHAVE_GIT_REVISION "unknown")
set(BEHAVE_GIT_DIRTY "false")
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short=12 HEAD
                  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} OUTPUT_VARIABLE _rev
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE _rc)
  if(_rc EQUAL 0 AND _rev)
    set(BEHAVE_GIT_REVISION ${_rev})
    execute_process(COMMAND ${GIT_EXECUTABLE} status --porcelain --untracked-files=no
                    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} OUTPUT_VARIABLE _st ERROR_QUIET)
    if(_st)
      set(BEHAVE_GIT_DIRTY "true")
    endif()
  endif()
endif()
configure_file(${CMAKE_CURRENT_LIST_DIR}/version.hpp.in ${CMAKE_BINARY_DIR}/generated/behave/version.hpp @ONLY)
add_library(behave_version INTERFACE)
target_include_directories(behave_version INTERFACE ${CMAKE_BINARY_DIR}/generated)
