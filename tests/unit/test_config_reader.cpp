#include <gtest/gtest.h>

#include <functional>

#include "behave/core/json_reader.hpp"

using namespace behave::core;

namespace {
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const JsonError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(JsonReader, ReadsValuesAndKeepsDefaults) {
  const auto j = parse_json(R"({"http":{"port":9000,"bind":"::1"},"debug":true})", "t.json");
  ObjectReader root(j, "");
  bool debug = false;
  root.read("debug", debug);
  auto http = root.child("http");
  int port = 8765;
  std::string bind = "127.0.0.1";
  double ping = 10.0;
  http.read("port", port, 1, 65535);
  http.read("bind", bind);
  http.read("ping_interval_s", ping, 0.1, 3600);
  http.finish();
  root.finish();
  EXPECT_TRUE(debug);
  EXPECT_EQ(port, 9000);
  EXPECT_EQ(bind, "::1");
  EXPECT_EQ(ping, 10.0);
}

TEST(JsonReader, ErrorsNameThePathTheValueAndTheRange) {
  const auto j = parse_json(R"({"http":{"port":70000}})", "t.json");
  ObjectReader root(j, "");
  auto http = root.child("http");
  int port = 0;
  EXPECT_EQ(error_of([&] { http.read("port", port, 1, 65535); }), "http.port = 70000: must be 1-65535");
  const auto k = parse_json(R"({"http":{"port":"80"}})", "t.json");
  ObjectReader r2(k, "");
  auto h2 = r2.child("http");
  EXPECT_NE(error_of([&] { h2.read("port", port, 1, 65535); }).find("http.port = \"80\": must be an integer"), std::string::npos);
}

TEST(JsonReader, UnknownKeysAreRejected) {
  const auto j = parse_json(R"({"http":{"prot":1}})", "t.json");
  ObjectReader root(j, "");
  auto http = root.child("http");
  int port = 0;
  http.read("port", port, 1, 65535);
  const std::string e = error_of([&] { http.finish(); });
  EXPECT_NE(e.find("http.prot: unknown key"), std::string::npos) << e;
  EXPECT_NE(e.find("port"), std::string::npos) << e;
}

TEST(JsonReader, EnumsListWhatIsAllowed) {
  const auto j = parse_json(R"({"smoothing":"fast"})", "t.json");
  ObjectReader root(j, "");
  std::string s = "causal";
  EXPECT_EQ(error_of([&] { root.read_enum("smoothing", s, {"paper", "causal", "none"}); }),
            "smoothing = \"fast\": must be one of \"paper\", \"causal\", \"none\"");
}

TEST(JsonReader, SyntaxErrorsGiveLineAndColumn) {
  const std::string e = error_of([] { parse_json("{\n  \"a\": 1,\n  \"b\": ]\n}", "cfg.json"); });
  EXPECT_EQ(e.rfind("cfg.json:3:", 0), 0u) << e;
  EXPECT_NE(e.find("invalid JSON"), std::string::npos) << e;
}

TEST(JsonReader, NonFiniteAndWrongTypes) {
  const auto j = parse_json(R"({"x":[1],"y":null,"z":1.5})", "t.json");
  ObjectReader root(j, "");
  double x = 0;
  bool y = false;
  int z = 0;
  EXPECT_NE(error_of([&] { root.read("x", x, 0, 1); }).find("x = [1]: must be a number"), std::string::npos);
  EXPECT_NE(error_of([&] { root.read("y", y); }).find("y = null: must be true or false"), std::string::npos);
  EXPECT_NE(error_of([&] { root.read("z", z, 0, 5); }).find("z = 1.5: must be an integer"), std::string::npos);
  EXPECT_NE(error_of([] { ObjectReader(nlohmann::json::array(), "http"); }).find("http = []: must be an object"), std::string::npos);
}
