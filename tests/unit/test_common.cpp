// core/common: the one RNG (reference sequences of the published algorithms), the hashes, and the
// option-table machinery (parse, validate, write, mount, rules, located errors).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numeric>
#include <set>

#include "behave/core/hash.hpp"
#include "behave/core/rng.hpp"
#include "behave/core/schema.hpp"
#include "wav.hpp"

using namespace behave::core;

// ---- RNG ------------------------------------------------------------------------------------------

TEST(Rng, SplitMix64AndXoshiro256StarStarMatchTheReferenceSequences) {
  // Vigna's splitmix64.c seeded with 0.
  std::uint64_t s = 0;
  EXPECT_EQ(splitmix64(s), 0xE220A8397B1DCDAFull);
  // xoshiro256** 1.0 with its state filled by splitmix64(0) (computed with an independent
  // implementation of the published algorithms).
  Rng r(0);
  EXPECT_EQ(r.next(), 0x99ec5f36cb75f2b4ull);
  EXPECT_EQ(r.next(), 0xbf6e1f784956452aull);
  EXPECT_EQ(r.next(), 0x1a5f849d4933e6e0ull);
  Rng a(42), b(42), c(43);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(a.next(), b.next());
  EXPECT_NE(Rng(42).next(), c.next());
  EXPECT_NE(mix_seed(1, 0), mix_seed(1, 1));
  EXPECT_NE(mix_seed(1, 0), mix_seed(2, 0));
  EXPECT_EQ(mix_seed(7, 9), mix_seed(7, 9));
}

TEST(Rng, DrawsHaveTheirDistributions) {
  Rng r(5);
  double lo = 1, hi = 0, sum = 0, sum2 = 0;
  const int n = 200000;
  std::vector<int> counts(7, 0);
  for (int i = 0; i < n; ++i) {
    const double u = r.uniform();
    lo = std::min(lo, u);
    hi = std::max(hi, u);
    const double z = r.normal();
    sum += z;
    sum2 += z * z;
    ++counts[r.below(7)];
  }
  EXPECT_GT(lo, 0.0);  // (0, 1): log(uniform()) is always finite
  EXPECT_LT(hi, 1.0);
  EXPECT_NEAR(sum / n, 0.0, 0.01);
  EXPECT_NEAR(sum2 / n, 1.0, 0.02);
  for (int k : counts) EXPECT_NEAR(k, n / 7.0, 0.02 * n / 7.0);
  EXPECT_THROW(r.below(0), std::invalid_argument);
  std::vector<int> v(50);
  std::iota(v.begin(), v.end(), 0);
  auto w = v;
  Rng(3).shuffle(w.begin(), w.end());
  EXPECT_NE(w, v);
  EXPECT_TRUE(std::is_permutation(w.begin(), w.end(), v.begin()));
  auto w2 = v;
  Rng(3).shuffle(w2.begin(), w2.end());
  EXPECT_EQ(w, w2) << "a seed gives the same order";
}

// ---- Hashes ------------------------------------------------------------------------------------------

TEST(Hash, Fnv1aAndSha256GiveTheReferenceValues) {
  Fnv1a h;
  h.add("a");
  EXPECT_EQ(h.value(), 0xaf63dc4c8601ec8cull);  // FNV-1a 64 of "a"
  EXPECT_EQ(hex64(0xaf63dc4c8601ec8cull), "af63dc4c8601ec8c");
  const std::string dir = behave::test::temp_dir("hash");
  std::ofstream(dir + "/f") << "behave\n";
  EXPECT_EQ(sha256_file(dir + "/f"), "f9d9c1f23767543773b6e982e6de93706ce5cbdc5caf1ed83b3323f15800a561");
  EXPECT_THROW(sha256_file(dir + "/missing"), std::runtime_error);
}

// ---- Option tables --------------------------------------------------------------------------------------

namespace {

enum class Mode { fast, slow };
struct Inner {
  int size = 3;
  double ratio = 0.5;
  bool operator==(const Inner&) const = default;
};
struct Options {
  bool on = false;
  int count = 4;
  double gain = 1.0;
  std::string name = "x";
  Mode mode = Mode::fast;
  std::vector<std::string> tags;
  Inner inner;
  bool operator==(const Options&) const = default;
};

std::string no_digits(const std::string& s) {
  return std::any_of(s.begin(), s.end(), ::isdigit) ? "must not contain digits" : "";
}

schema::Schema<Inner> inner_schema() {
  schema::Schema<Inner> t;
  t.add(schema::integer<Inner>({"size"}, &Inner::size, 1, 9, "a size"));
  t.add(schema::number_open<Inner>({"ratio"}, &Inner::ratio, 0.0, 1.0, " (a fraction)", "a ratio"));
  t.rule([](const Inner& i, const schema::Paths& p) {
    if (i.size > 5 && i.ratio > 0.9) throw JsonError(p("ratio") + ": too high for " + p("size") + " above 5");
  });
  return t;
}

const schema::Schema<Options>& options_schema() {
  static const schema::Schema<Options> s = [] {
    schema::Schema<Options> t;
    t.add(schema::boolean<Options>({"on"}, &Options::on, "switch"));
    t.add(schema::integer<Options>({"count"}, &Options::count, 0, 10, "how many"));
    t.add(schema::number<Options>({"gain"}, &Options::gain, 0.0, 4.0, "how much"));
    t.add(schema::text<Options>({"name"}, &Options::name, 8, false, "a name", &no_digits));
    t.add(schema::choice<Options>({"mode"}, &Options::mode, {"fast", "slow"}, "a mode"));
    t.add(schema::strings<Options>({"tags"}, &Options::tags, 3, nullptr, "at most 3", "labels"));
    t.mount({"deep", "inner"}, inner_schema(), [](Options& o) -> Inner& { return o.inner; });
    return t;
  }();
  return s;
}

std::string parse_error(const nlohmann::json& j) {
  try {
    Options o;
    options_schema().parse(j, o);
  } catch (const JsonError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Schema, ParsesWritesAndRoundTrips) {
  Options o;
  options_schema().parse(nlohmann::json::parse(R"({"count": 7, "deep": {"inner": {"size": 2}}, "mode": "slow"})"), o);
  EXPECT_EQ(o.count, 7);
  EXPECT_EQ(o.inner.size, 2);
  EXPECT_EQ(o.mode, Mode::slow);
  EXPECT_EQ(o.gain, 1.0) << "absent keys keep their values";
  const auto j = options_schema().write(o);
  // Every key, in table order; nested paths become nested objects.
  EXPECT_EQ(j.dump(),
            R"({"on":false,"count":7,"gain":1,"name":"x","mode":"slow","tags":[],"deep":{"inner":{"size":2,"ratio":0.5}}})");
  Options back;
  options_schema().parse(nlohmann::json::parse(j.dump()), back);
  EXPECT_EQ(back, o);
  const auto docs = schema::describe(options_schema(), Options{});
  ASSERT_EQ(docs.size(), 8u);
  EXPECT_EQ(docs[6].path, "deep.inner.size");
  EXPECT_EQ(docs[6].allowed, "1-9");
  EXPECT_EQ(docs[6].default_value, 3);
  EXPECT_EQ(docs[4].allowed, "\"fast\", \"slow\"");
}

TEST(Schema, ErrorsNameTheFullPathTheValueAndWhatIsAllowed) {
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"count": 11})")), "count = 11: must be 0-10");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"deep": {"inner": {"size": 0}}})")), "deep.inner.size = 0: must be 1-9");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"deep": {"inner": {"ratio": 1}}})")),
            "deep.inner.ratio = 1: must be a number above 0 and below 1 (a fraction)");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"name": "a1"})")), "name = \"a1\": must not contain digits");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"mode": "slwo"})")), "mode = \"slwo\": must be one of \"fast\", \"slow\"; did you mean \"slow\"?");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"tags": ["a", "a"]})")), "tags[1] = \"a\": listed twice");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"deep": {"inner": {"sise": 1}}})")),
            "deep.inner.sise: unknown key; did you mean \"size\"? (allowed here: size, ratio)");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"cuont": 1})")),
            "cuont: unknown key; did you mean \"count\"? (allowed here: on, count, gain, name, mode, tags, deep)");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"deep": {"inner": {"size": 6, "ratio": 0.95}}})")),
            "deep.inner.ratio: too high for deep.inner.size above 5");
  EXPECT_EQ(parse_error(nlohmann::json::parse(R"({"deep": 3})")), "deep = 3: must be an object");
}

TEST(Schema, ValidatesAStructBuiltInCodeWithTheSameMessages) {
  EXPECT_NO_THROW(options_schema().validate(Options{}));
  auto expect = [](const Options& o, const std::string& what) {
    try {
      options_schema().validate(o);
      ADD_FAILURE() << "accepted: " << what;
    } catch (const JsonError& e) {
      EXPECT_EQ(std::string(e.what()), what);
    }
  };
  Options o;
  o.count = -1;
  expect(o, "count = -1: must be 0-10");
  o = {};
  o.gain = std::nan("");
  expect(o, "gain = null: must be 0 to 4");
  o = {};
  o.name = "";
  expect(o, "name = \"\": must not be empty");
  o = {};
  o.tags = {"a", "b", "c", "d"};
  expect(o, "tags = [\"a\",\"b\",\"c\",\"d\"]: must have at most 3 items");
  o = {};
  o.inner = {7, 0.99};
  expect(o, "deep.inner.ratio: too high for deep.inner.size above 5");
  o = {};
  o.mode = static_cast<Mode>(5);
  expect(o, "mode = 5: must be one of \"fast\", \"slow\"");
}
