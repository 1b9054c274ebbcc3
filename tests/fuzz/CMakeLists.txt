# Fuzz targets, one per parser of outside input (tests/fuzz/README.md). Each target is one
# LLVMFuzzerTestOneInput in fuzz_<name>.cpp, with its seed corpus in corpus/<name>/, its
# dictionary in dict/<name>.dict (when it has one) and every input that ever crashed it in
# regressions/<name>/.
#
# - With BEHAVE_FUZZ (the `fuzz` preset: clang, libFuzzer, ASan + UBSan): executables fuzz_<name>,
#   the aggregate target `fuzz`, and per target two tests labelled "fuzz": fuzz_replay.<name>
#   (every committed input once) and fuzz_smoke.<name> (BEHAVE_FUZZ_SMOKE_S seconds of fuzzing on
#   a scratch copy of the seeds). scripts/fuzz.sh runs the long campaigns.
# - Otherwise (GCC, the release and asan presets): fuzz_<name>_replay, the same target linked with
#   replay_main.cpp, and the test fuzz_replay.<name>: the committed inputs replay in every build.
set(BEHAVE_FUZZ_SMOKE_S 10 CACHE STRING "Seconds of fuzzing per target in the fuzz_smoke tests")

set(_fuzz_targets ws_control pcm udp http_target authorization config manifest selftest corpus_json openface_csv
                  audio_file)
set(_libs_ws_control behave::net behave::conversation)
set(_libs_pcm behave::net)
set(_libs_udp behave::net)
set(_libs_http_target behave::net)
set(_libs_authorization behave::net)
set(_libs_config behave::config behave::common)
set(_libs_manifest behave::manifest)
set(_libs_selftest behave::manifest)
set(_libs_corpus_json behave::corpus)
set(_libs_openface_csv behave::corpus)
set(_libs_audio_file behave::features)

if(BEHAVE_FUZZ)
  add_custom_target(fuzz)
endif()
foreach(t IN LISTS _fuzz_targets)
  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t} ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${t})
  if(BEHAVE_FUZZ)
    set(exe fuzz_${t})
    add_executable(${exe} fuzz_${t}.cpp)
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
    add_dependencies(fuzz ${exe})
    add_test(NAME fuzz_replay.${t} COMMAND ${exe} -runs=0 ${inputs})
    set(dict ${CMAKE_CURRENT_SOURCE_DIR}/dict/${t}.dict)
    if(NOT EXISTS ${dict})
      set(dict "")
    endif()
    add_test(NAME fuzz_smoke.${t}
             COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/smoke.sh $<TARGET_FILE:${exe}> ${BEHAVE_FUZZ_SMOKE_S}
                     ${CMAKE_CURRENT_BINARY_DIR}/smoke/${t} "${dict}" ${inputs})
    set_tests_properties(fuzz_smoke.${t} PROPERTIES LABELS fuzz TIMEOUT 600)
  else()
    set(exe fuzz_${t}_replay)
    add_executable(${exe} fuzz_${t}.cpp replay_main.cpp)
    add_test(NAME fuzz_replay.${t} COMMAND ${exe} ${inputs})
  endif()
  target_link_libraries(${exe} PRIVATE behave_defaults ${_libs_${t}})
  target_include_directories(${exe} PRIVATE ${CMAKE_SOURCE_DIR}/net/src)
  set_tests_properties(fuzz_replay.${t} PROPERTIES LABELS fuzz TIMEOUT 300)
endforeach()
