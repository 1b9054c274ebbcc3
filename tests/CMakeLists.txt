# Tests: GoogleTest binaries run by CTest, labelled by layer: unit, golden (openSMILE parity),
# cli (the programs run as a user runs them). scripts/test.sh runs them all in the Release build
# and again in the ASan/UBSan build (preset asan).
include(GoogleTest)

# The fuzz preset builds the fuzz targets alone (with libFuzzer); every other build replays their
# inputs as tests labelled "fuzz".
add_subdirectory(fuzz)
if(BEHAVE_FUZZ)
  return()
endif()

add_library(behave_test_support STATIC support/wav.cpp support/lld_compare.cpp support/process.cpp support/daemon.cpp
                                       support/synth_corpus.cpp support/pulse.cpp)
target_include_directories(behave_test_support PUBLIC support)
target_compile_definitions(behave_test_support PUBLIC BEHAVE_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                                      BEHAVE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                                      BEHAVE_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
target_link_libraries(behave_test_support PUBLIC behave_defaults behave::features PkgConfig::SNDFILE GTest::gtest)

function(behave_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE behave_test_support GTest::gtest_main ${T_LIBS})
  gtest_discover_tests(${name} PROPERTIES LABELS "${T_LABELS}" DISCOVERY_TIMEOUT 60)
endfunction()

behave_test(test_features_unit
  SOURCES unit/test_dsp.cpp unit/test_features_synthetic.cpp unit/test_streaming.cpp unit/test_audio.cpp unit/test_csv.cpp
  LIBS behave::features
  LABELS "unit")
target_include_directories(test_features_unit PRIVATE ${CMAKE_SOURCE_DIR}/features/src)

behave_test(test_features_golden
  SOURCES golden/test_parity.cpp golden/test_synthetic_reference.cpp
  LIBS behave::features
  LABELS "golden")

behave_test(test_modules_unit
  SOURCES unit/test_core_channels.cpp unit/test_config_reader.cpp unit/test_common.cpp unit/test_daemon_config.cpp
          unit/test_net_udp_audio.cpp
  LIBS behave::behaviour behave::common behave::config behave::net
  LABELS "unit")

behave_test(test_core_corpus
  SOURCES unit/test_corpus.cpp unit/test_postprocess.cpp unit/test_formats.cpp unit/test_rules.cpp unit/test_metrics.cpp
  LIBS behave::corpus behave::metrics behave::stream behave::formats behave::rules behave::common
  LABELS "unit")

# The stream library with a stub behaviour source and the rules teacher (no LibTorch).
behave_test(test_stream
  SOURCES unit/test_stream.cpp
  LIBS behave::stream behave::rules
  LABELS "unit")

# Partner streams, modes, listening and idle behaviour, expressivity (core/conversation, no LibTorch).
behave_test(test_conversation
  SOURCES unit/test_conversation.cpp
  LIBS behave::conversation behave::rules behave::stream nlohmann_json::nlohmann_json
  LABELS "unit")

# Every configuration key has an effect: a registry {key -> check} run against the modules that
# consume the keys (the stream library, the bundle, the network modules); the daemon-only keys are
# checked by test_config_effects_e2e. Fails when a key of daemon_schema() has no entry.
behave_test(test_config_effects
  SOURCES unit/test_config_effects.cpp
  LIBS behave_ws_client behave::config behave::stream behave::infer behave::net nlohmann_json::nlohmann_json spdlog::spdlog
       Boost::boost
  LABELS "unit")
target_include_directories(test_config_effects PRIVATE net)

# Networks, bundles and training: the translation units that include LibTorch.
behave_test(test_core_nn
  SOURCES unit/test_nets.cpp unit/test_bundle.cpp unit/test_generate.cpp unit/test_fgd.cpp
  LIBS behave::infer_torch behave::eval behave::common
  LABELS "unit")

# The evaluation protocol called directly (LibTorch is linked through the FGD encoder; no
# translation unit here includes it).
behave_test(test_evaluation
  SOURCES unit/test_evaluation.cpp
  LIBS behave::eval behave::common
  LABELS "unit")

behave_test(test_training
  SOURCES unit/test_training.cpp
  LIBS behave::train behave::infer_torch
  LABELS "train")
target_include_directories(test_training PRIVATE ${CMAKE_SOURCE_DIR}/core/train/src)

behave_test(test_cli
  SOURCES cli/test_cli_features.cpp cli/test_cli_train.cpp cli/test_cli_evaluate.cpp cli/test_cli_dialogue.cpp
  LIBS behave::features nlohmann_json::nlohmann_json
  LABELS "cli")
add_dependencies(test_cli behave)

# A blocking Beast HTTP/WebSocket client for the tests (compiled once: Beast is slow to compile).
add_library(behave_ws_client STATIC net/ws_client.cpp)
target_include_directories(behave_ws_client PUBLIC net)
target_link_libraries(behave_ws_client PUBLIC behave_defaults Boost::boost Threads::Threads)

# The real behaved on loopback (WebSocket, UDP, ZeroMQ, signals).
behave_test(test_e2e
  SOURCES e2e/test_daemon.cpp e2e/test_conversation_e2e.cpp
  LIBS behave_ws_client behave::net behave::formats behave::features nlohmann_json::nlohmann_json PkgConfig::ZMQ Boost::boost
  LABELS "e2e")
target_include_directories(test_e2e PRIVATE net)
add_dependencies(test_e2e behaved)

# The microphone path on a real (virtual) capture device: a private PulseAudio server per test.
# Label "mic" (one label: behave_test passes a single label to gtest_discover_tests), which the ASan run leaves out. Under ASan, a server killed while the capture stream is
# starting sent PortAudio's ALSA thread into a loop of "Expression ... failed" lines (10^8 in
# minutes) that the daemon did not detect (issue 14, open).
behave_test(test_mic
  SOURCES e2e/test_mic.cpp
  LIBS behave_ws_client nlohmann_json::nlohmann_json Boost::boost
  LABELS "mic")
target_include_directories(test_mic PRIVATE net)
add_dependencies(test_mic behaved)

# The keys only behaved reads, on the real daemon: a few runs with many keys changed at once,
# compared with a run at the defaults. One process for the whole file, so that each run happens once.
add_executable(test_config_effects_e2e e2e/test_config_effects_e2e.cpp)
target_link_libraries(test_config_effects_e2e PRIVATE behave_test_support GTest::gtest_main behave_ws_client behave::net
                      behave::features nlohmann_json::nlohmann_json PkgConfig::ZMQ Boost::boost)
target_include_directories(test_config_effects_e2e PRIVATE net)
add_dependencies(test_config_effects_e2e behaved)
add_test(NAME e2e.ConfigEffects COMMAND test_config_effects_e2e)
set_tests_properties(e2e.ConfigEffects PROPERTIES LABELS "e2e" TIMEOUT 600)

# Wire protocols on loopback: UDP frames and audio ingest, Greta's ZeroMQ stream, VMC/OSC.
behave_test(test_net
  SOURCES net/test_sinks.cpp net/test_udp_ingest.cpp
  LIBS behave::net behave::formats behave::features spdlog::spdlog PkgConfig::ZMQ Boost::boost nlohmann_json::nlohmann_json
  LABELS "net")
target_include_directories(test_net PRIVATE ${CMAKE_SOURCE_DIR}/net/src)

# The HTTP + WebSocket server on loopback (protocols.md §2).
behave_test(test_net_http
  SOURCES net/test_http_server.cpp
  LIBS behave_ws_client behave::net nlohmann_json::nlohmann_json spdlog::spdlog Boost::boost
  LABELS "net")
target_include_directories(test_net_http PRIVATE ${CMAKE_SOURCE_DIR}/net/src ${CMAKE_CURRENT_SOURCE_DIR}/net)

# behaved links neither core/train nor core/eval: none of their symbols is in its binary.
add_test(NAME build.DaemonLinksNeitherTrainerNorEvaluation
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/linkage/daemon_links.sh $<TARGET_FILE:behaved> $<TARGET_FILE:behave-torch>)
set_tests_properties(build.DaemonLinksNeitherTrainerNorEvaluation PROPERTIES LABELS "cli")
# behave links no LibTorch (it executes behave-torch for the commands that need networks).
add_test(NAME build.BehaveLinksNoLibTorch
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/linkage/behave_links.sh $<TARGET_FILE:behave> $<TARGET_FILE:behave-torch>)
set_tests_properties(build.BehaveLinksNoLibTorch PROPERTIES LABELS "cli")

# The unit file's hardening: systemd-analyze's exposure score (0 = locked down, 10 = none) must
# stay at most 2.5 (it is 1.8: MemoryDenyWriteExecute is off for oneDNN's JIT, the audio devices
# are allowed for the microphone).
find_program(SYSTEMD_ANALYZE systemd-analyze)
if(SYSTEMD_ANALYZE)
  add_test(NAME systemd.UnitExposureAtMost2_5
           COMMAND sh -c "${SYSTEMD_ANALYZE} security --offline=yes ${CMAKE_BINARY_DIR}/systemd/behaved.service | awk '/Overall exposure level/ { v = $(NF-2) } END { print \"exposure \" v; exit !(v != \"\" && v + 0 <= 2.5) }'")
  set_tests_properties(systemd.UnitExposureAtMost2_5 PROPERTIES LABELS "cli")
endif()

# The live viewer in headless Chromium, driven over the DevTools protocol, against the real daemon.
behave_test(test_viewer
  SOURCES e2e/test_viewer.cpp
  LIBS behave_ws_client nlohmann_json::nlohmann_json Boost::boost
  LABELS "e2e")
target_include_directories(test_viewer PRIVATE net)
add_dependencies(test_viewer behaved)

# Installing: the staged tree of `cmake --install` (every file, the unit's paths, man pages, the
# programs run from /), and the Debian package installed, run and purged (root; else skipped).
add_test(NAME install.StagedTreeIsCompleteAndRunsFromRoot
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.sh ${CMAKE_BINARY_DIR} ${CMAKE_SOURCE_DIR})
set_tests_properties(install.StagedTreeIsCompleteAndRunsFromRoot PROPERTIES LABELS "install" TIMEOUT 180)
if(NOT BEHAVE_SANITIZE AND NOT BEHAVE_FUZZ)  # the package is built from the release build only
  add_test(NAME install.DebianPackageInstallsRunsAndPurges
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/check_package.sh ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
  set_tests_properties(install.DebianPackageInstallsRunsAndPurges PROPERTIES LABELS "install" TIMEOUT 600 SKIP_RETURN_CODE 77)
endif()

# Scale-out: HAProxy with deploy/haproxy/haproxy.cfg in front of three behaved (bundled model),
# 60 real-time streams, a killed instance, a rolling restart (label "scaleout": three daemons and
# 60 real-time streams are too much for the sanitizer build's speed, which leaves it out).
behave_test(test_scaleout
  SOURCES e2e/test_scaleout.cpp
  LIBS behave_ws_client behave::features nlohmann_json::nlohmann_json
  LABELS "scaleout")
target_include_directories(test_scaleout PRIVATE net)
add_dependencies(test_scaleout behaved)

# The deployment files against the daemon: deploy/k8s (ports, probe paths, the drain timeout and
# the grace period, selectors, the configuration through behaved --check-config), both HAProxy
# configurations (routing rules, and `haproxy -c` when installed), the Containerfile; and the
# checker shown to catch deliberately broken copies.
add_test(NAME deploy.ManifestsAgreeWithTheDaemon
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/check_deploy.py ${CMAKE_SOURCE_DIR} $<TARGET_FILE:behaved>)
add_test(NAME deploy.CheckerCatchesBrokenCopies
         COMMAND python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/check_deploy.py ${CMAKE_SOURCE_DIR} $<TARGET_FILE:behaved> --self-test)
set_tests_properties(deploy.ManifestsAgreeWithTheDaemon deploy.CheckerCatchesBrokenCopies PROPERTIES LABELS "install" TIMEOUT 120
                     SKIP_RETURN_CODE 77)
