// The one number parser (host/parse_number.h), the command-line helper every tool uses
// (host/cli.h) and the JSON writer (host/json.h JsonWriter): the examples of issue 15
// ("--arena-bytes 1e9 must not become 1", "--seed abc", "--calib 12abc", "4294967300"),
// the exit codes, and JSON that parses back whatever the strings hold.
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "host/cli.h"
#include "host/json.h"
#include "host/parse_number.h"

namespace dtrt {
namespace {

template <class T>
bool parses(const char* text, T lo, T hi, T* out) {
  char why[96];
  return parse_number(text, lo, hi, out, why, sizeof why);
}

TEST(ParseNumber, IntegersAreWholeStringsInRange) {
  uint64_t u = 7;
  EXPECT_TRUE(parses<uint64_t>("18446744073709551615", 0, UINT64_MAX, &u));
  EXPECT_EQ(u, UINT64_MAX);
  for (const char* bad : {"", "abc", "1e3", "1e9", "12abc", "1.0", " 5", "5 ", "+5", "-1", "0x10", "18446744073709551616",
                          "99999999999999999999999"}) {
    u = 7;
    EXPECT_FALSE(parses<uint64_t>(bad, 0, UINT64_MAX, &u)) << bad;
    EXPECT_EQ(u, 7u) << "unchanged on failure: " << bad;
  }
  uint32_t w = 0;
  EXPECT_FALSE(parses<uint32_t>("4294967300", 0, UINT32_MAX, &w)) << "must not wrap to 4";
  EXPECT_TRUE(parses<uint32_t>("4294967295", 0, UINT32_MAX, &w));
  EXPECT_EQ(w, UINT32_MAX);
  int i = 0;
  EXPECT_TRUE(parses<int>("-16", -16, 16, &i));
  EXPECT_EQ(i, -16);
  EXPECT_FALSE(parses<int>("-17", -16, 16, &i));
  EXPECT_FALSE(parses<int>("--1", -16, 16, &i));
  EXPECT_FALSE(parses<int>("-", -16, 16, &i));
  int64_t s = 0;
  EXPECT_TRUE(parses<int64_t>("-9223372036854775808", INT64_MIN, INT64_MAX, &s));
  EXPECT_EQ(s, INT64_MIN);
  EXPECT_FALSE(parses<int64_t>("9223372036854775808", INT64_MIN, INT64_MAX, &s));
}

TEST(ParseNumber, RealsAreFiniteDecimals) {
  double d = 0;
  EXPECT_TRUE(parses<double>("1e9", 0, 1e12, &d));
  EXPECT_EQ(d, 1e9);
  EXPECT_TRUE(parses<double>(".5", 0, 1, &d));
  EXPECT_EQ(d, 0.5);
  EXPECT_TRUE(parses<double>("-2.5e-1", -1, 1, &d));
  EXPECT_EQ(d, -0.25);
  for (const char* bad : {"", "nan", "inf", "-inf", "1e400", "0x1p3", "1e", "e5", ".", "12abc", " 1", "1,5", "2"})
    EXPECT_FALSE(parses<double>(bad, -1, 1, &d)) << bad;
}

// Masks (--camera-valid) alone take hex; every other integer still refuses "0x10".
TEST(ParseNumber, MasksAreDecimalOrHexInRange) {
  char why[96];
  uint64_t m = 7;
  for (const auto& [text, value] : std::vector<std::pair<const char*, uint64_t>>{
           {"59", 59}, {"0x3b", 0x3b}, {"0X3B", 0x3b}, {"0x0", 0}, {"0", 0}, {"0xff", 0xff}, {"255", 255}}) {
    EXPECT_TRUE(parse_mask(text, 0xff, &m, why, sizeof why)) << text;
    EXPECT_EQ(m, value) << text;
  }
  for (const char* bad : {"", "0x", "x3b", "0x3g", "3b", "-1", "+3", " 0x3b", "0x3b ", "0x100", "256", "0b101", "1e2"}) {
    m = 7;
    EXPECT_FALSE(parse_mask(bad, 0xff, &m, why, sizeof why)) << bad;
    EXPECT_EQ(m, 7u) << "unchanged on failure: " << bad;
    EXPECT_STREQ(why, "expected a bit mask in [0, 0xff] (decimal or 0x hex)");
  }
  EXPECT_FALSE(parse_mask("0x10000000000000000", UINT64_MAX, &m, why, sizeof why)) << "17 hex digits overflow";
  EXPECT_TRUE(parse_mask("0xffffffffffffffff", UINT64_MAX, &m, why, sizeof why));
  EXPECT_EQ(m, UINT64_MAX);
  uint32_t n = 0;
  EXPECT_FALSE(parses<uint32_t>("0x10", 0, 100, &n)) << "counts stay decimal";
}

TEST(ParseNumber, StatusNamesTheOptionTheTextAndTheRange) {
  uint64_t v = 0;
  const Status st = parse_number<uint64_t>("--seed", "abc\x01", 0, 100, &v);
  EXPECT_EQ(st.code, StatusCode::kInvalidArgument);
  EXPECT_STREQ(st.message, "invalid argument: --seed 'abc?': expected an integer in [0, 100]");
}

// Runs a Cli over argv; returns parse()'s result.
int run(Cli& cli, std::vector<std::string> args) {
  args.insert(args.begin(), "dt-test");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(&a[0]);
  return cli.parse(static_cast<int>(argv.size()), argv.data());
}

TEST(Cli, NumbersGoThroughTheStrictParser) {
  for (const char* bad : {"1e9", "abc", "12abc", "-3", "4294967300"}) {
    Cli cli("dt-test", "test");
    uint32_t n = 5;
    cli.number("--arena-bytes", &n, 0u, UINT32_MAX, "bytes");
    EXPECT_EQ(run(cli, {"--arena-bytes", bad}), kExitUsage) << bad;
  }
  Cli cli("dt-test", "test");
  uint64_t seed = 1;
  double ms = 40;
  int threads = 2;
  cli.number("--seed", &seed, uint64_t{0}, UINT64_MAX, "seed");
  cli.number("--window-ms", &ms, 0.001, 1e6, "window");
  cli.threads(&threads);
  ASSERT_EQ(run(cli, {"--seed", "7", "--seed", "1000", "--window-ms", "1e3", "--threads=3"}), kCliContinue);
  EXPECT_EQ(seed, 1000u) << "the last of a repeated option counts";
  EXPECT_EQ(ms, 1000.0);
  EXPECT_EQ(threads, 3);
}

TEST(Cli, MaskOptionReadsHexAndRefusesBitsAboveItsRange) {
  {
    Cli cli("dt-test", "test");
    uint32_t valid = 0xffffffffu;
    cli.mask("--camera-valid", &valid, 0xff, "cameras");
    ASSERT_EQ(run(cli, {"--camera-valid", "0x3b"}), kCliContinue);
    EXPECT_EQ(valid, 0x3bu);
  }
  for (const char* bad : {"0x100", "0x3g", "abc", "-1"}) {
    Cli cli("dt-test", "test");
    uint32_t valid = 0xffffffffu;
    cli.mask("--camera-valid", &valid, 0xff, "cameras");
    EXPECT_EQ(run(cli, {"--camera-valid", bad}), kExitUsage) << bad;
    EXPECT_EQ(valid, 0xffffffffu) << bad;
  }
}

TEST(Cli, HelpAndVersionExitZeroAndMistakesExitTwo) {
  {
    Cli cli("dt-test", "test");
    EXPECT_EQ(run(cli, {"--help"}), kExitOk);
  }
  {
    Cli cli("dt-test", "test");
    EXPECT_EQ(run(cli, {"--version"}), kExitOk);
  }
  {
    Cli cli("dt-test", "test");
    std::string m;
    cli.model(&m).required();
    EXPECT_EQ(run(cli, {}), kExitUsage);
    EXPECT_EQ(run(cli, {"--model"}), kExitUsage);
  }
  {
    Cli cli("dt-test", "test");
    EXPECT_EQ(run(cli, {"--no-such-option", "1"}), kExitUsage);
  }
  {
    Cli cli("dt-test", "test");
    std::string k = "auto";
    cli.kernels(&k);
    EXPECT_EQ(run(cli, {"--kernels", "sse9"}), kExitUsage);
  }
  const std::string v = version_text("dt-test");
  EXPECT_EQ(v.rfind("dt-test 0.", 0), 0u) << v;
  EXPECT_NE(v.find("git "), std::string::npos) << v;
  EXPECT_NE(v.find("scalar"), std::string::npos) << v;
}

TEST(Cli, RepeatedAndListOptionsKeepEveryValueAndLeavePositionalsAlone) {
  Cli cli("dt-test", "test");
  std::vector<std::string> cams, files;
  std::string in, out;
  cli.texts("--cam", &cams, "SPEC", "camera");
  cli.list("--inputs", &files, "A,B", "files");
  cli.positional("in", &in, "input");
  cli.out(&out);
  ASSERT_EQ(run(cli, {"--cam", "v4l2:/dev/video0,fmt=NV12", "--cam", "synthetic", "w.safetensors", "--inputs",
                      "a,b", "--inputs", "c", "-o", "x.dtm"}),
            kCliContinue);
  EXPECT_EQ(cams, (std::vector<std::string>{"v4l2:/dev/video0,fmt=NV12", "synthetic"}));
  EXPECT_EQ(files, (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_EQ(in, "w.safetensors");
  EXPECT_EQ(out, "x.dtm");
}

TEST(Cli, TheDataDirectoryComesFromTheProgramsOwnPath) {
  // The unit tests run from build/test/ of a checkout: the build-tree case.
  const std::string d = data_dir();
  ASSERT_FALSE(d.empty());
  EXPECT_EQ(d.substr(d.size() - 9), "/firmware") << d;
  EXPECT_EQ(default_rig_path(), d + "/rigs/nuscenes6.json");
}

TEST(JsonWriter, AnyStringGivesJsonThatParsesBack) {
  const std::string names[] = {"q\"x.dtm", "back\\slash", "tab\tnew\nline\x01", "caf\xc3\xa9", "bad\xff\xfe utf8",
                               "trunc\xe2\x82"};
  JsonWriter j;
  j.begin_object();
  for (const std::string& n : names) j.key(n).begin_object().field("name", n).field("n", 3).field("x", 0.1).end_object();
  j.key("list").begin_array().value(1.5).value(true).value("s").value(std::numeric_limits<double>::infinity()).end_array();
  j.end_object();
  JsonValue v;
  std::string err;
  ASSERT_TRUE(parse_json(j.text(), &v, &err)) << err << "\n" << j.text();
  ASSERT_TRUE(v.is_object());
  EXPECT_EQ(v.get("q\"x.dtm")->get("name")->text, "q\"x.dtm");
  EXPECT_EQ(v.get("tab\tnew\nline\x01")->get("name")->text, "tab\tnew\nline\x01");
  EXPECT_EQ(v.get("caf\xc3\xa9")->get("x")->number, 0.1);
  EXPECT_EQ(v.get("bad\xef\xbf\xbd\xef\xbf\xbd utf8")->get("n")->number, 3);
  EXPECT_TRUE(v.get("list")->items[3].is_null()) << "a non-finite number is null";
}

}  // namespace
}  // namespace dtrt
