# behave is two programs (tools/commands.hpp): `behave`, which links no LibTorch and runs the
# commands that need no network (features, rules, evaluate --no-fgd, --version, --help), and `behave-torch`, the whole
# tool, which `behave` executes for train, generate, evaluate and model.
add_library(behave_cli_light STATIC commands.cpp batch.cpp dialogue.cpp features_cmd.cpp rules_cmd.cpp evaluate_cmd.cpp eval_report.cpp svg_plot.cpp)
target_include_directories(behave_cli_light PUBLIC .)
target_link_libraries(behave_cli_light PUBLIC behave::features behave::rules behave::conversation behave::stream behave::formats behave::common behave_version
                      behave::eval_protocol behave::manifest behave::corpus CLI11::CLI11)

add_executable(behave behave.cpp)
target_link_libraries(behave PRIVATE behave_cli_light)

add_executable(behave-torch behave_torch.cpp train_cmd.cpp generate_cmd.cpp evaluate_fgd.cpp)
target_link_libraries(behave-torch PRIVATE behave_cli_light behave::infer behave::train behave::eval CLI11::CLI11)
add_dependencies(behave behave-torch)
