# Two link units: the metrics need no LibTorch; the FGD encoder does, and the evaluation protocol
# (conditions, every metric per condition, the report) uses it.
add_library(behave_metrics STATIC
  src/metrics/statistics.cpp src/metrics/kde_pca.cpp src/metrics/frechet.cpp src/metrics/dynamics.cpp
  src/metrics/beats.cpp src/metrics/agreement.cpp src/metrics/events.cpp src/metrics/diversity.cpp)
add_library(behave::metrics ALIAS behave_metrics)
target_include_directories(behave_metrics PUBLIC include)
target_link_libraries(behave_metrics PUBLIC behave_defaults behave::behaviour PRIVATE behave::common)

add_library(behave_eval STATIC src/fgd.cpp src/evaluation.cpp src/scoring.cpp)
add_library(behave::eval ALIAS behave_eval)
target_include_directories(behave_eval PUBLIC include)
target_link_libraries(behave_eval
  PUBLIC behave_defaults behave::metrics behave::behaviour nlohmann_json::nlohmann_json
  PRIVATE behave::infer_torch behave::common behave_version)
