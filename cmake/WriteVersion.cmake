# Script mode (cmake -P), run on every build: writes DST from SRC with the checkout's revision.
# configure_file leaves DST untouched when nothing changed, so nothing recompiles then.
# Inputs: SRC, DST, SOURCE_DIR, VERSION, GIT (may be empty).
set(BEHAVE_GIT_REVISION "unknown")
set(BEHAVE_GIT_DIRTY "false")
if(GIT)
  execute_process(COMMAND ${GIT} rev-parse --short=12 HEAD
                  WORKING_DIRECTORY ${SOURCE_DIR} OUTPUT_VARIABLE _rev
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE _rc)
  if(_rc EQUAL 0 AND _rev)
    set(BEHAVE_GIT_REVISION ${_rev})
    execute_process(COMMAND ${GIT} status --porcelain --untracked-files=no
                    WORKING_DIRECTORY ${SOURCE_DIR} OUTPUT_VARIABLE _st ERROR_QUIET)
    if(_st)
      set(BEHAVE_GIT_DIRTY "true")
    endif()
  endif()
endif()
configure_file(${SRC} ${DST} @ONLY)
