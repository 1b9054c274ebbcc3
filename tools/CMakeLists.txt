add_executable(behave behave.cpp features_cmd.cpp train_cmd.cpp generate_cmd.cpp rules_cmd.cpp evaluate_cmd.cpp eval_report.cpp svg_plot.cpp)
target_link_libraries(behave PRIVATE behave::features behave::infer behave::rules behave::stream behave::formats behave::train behave::eval behave::common behave_version CLI11::CLI11)
