// Runs a program of the build (build/bin) with arguments and captures its exit status, stdout
// and stderr. Bounded: the child is killed after `timeout_s`.
#pragma once

#include <string>
#include <vector>

namespace behave::test {

struct RunResult {
  int exit_code = -1;   // -1 if killed by a signal or timed out
  int signal = 0;
  bool timed_out = false;
  std::string out, err;
};

std::string bin_path(const std::string& program);
RunResult run_program(const std::string& program, const std::vector<std::string>& args, double timeout_s = 60.0);

}  // namespace behave::test
