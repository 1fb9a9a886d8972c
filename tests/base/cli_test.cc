// The shared command-line layer: value parsers, option binding, subcommands,
// and the one-line usage errors every binary prints.
#include "server/base/cli.h"

#include <gtest/gtest.h>

#include <vector>

namespace cvbar::cli {
namespace {

// A program shaped like cvbar-pose: global options, commands with arguments
// and their own options.
struct Fixture {
  HostPort connect{"127.0.0.1", 7700};
  bool json = false;
  std::string name;
  std::optional<int64_t> at;
  int count = 0;
  std::optional<Rect> rect;
  std::optional<Eigen::Vector3d> head;
  CommandLine cl{"cvbar-test", "Tests the command line."};

  Fixture() {
    cl.options()
        .Value("connect", &connect, "HOST:PORT", "server (default 127.0.0.1:7700)")
        .Flag("json", &json, "JSON lines")
        .Value("head", &head, "X,Y,Z", "fixed head, metres");
    cl.AddCommand("get", "one pose").Arg("NAME", &name).Value("at", &at, "NS", "time, ns");
    cl.AddCommand("watch", "stream").Value("count", &count, "N", "frames (default 0)");
    cl.AddCommand("teach", "teach a colour")
        .Value("rect", &rect, "X,Y,W,H", "image rectangle")
        .Required();
  }
  Result<CommandLine::Parsed> Parse(std::vector<const char*> args) {
    args.insert(args.begin(), "cvbar-test");
    return cl.Parse(static_cast<int>(args.size()), args.data());
  }
  std::string Error(std::vector<const char*> args) {
    Result<CommandLine::Parsed> r = Parse(std::move(args));
    return r.ok() ? "(ok)" : r.status().message();
  }
};

TEST(CliValues, ParseVectorsRectsAndEndpoints) {
  Eigen::Vector3d v;
  ASSERT_TRUE(ParseValue("0.1,-2,3e-1", &v).ok());
  EXPECT_EQ(v, Eigen::Vector3d(0.1, -2, 0.3));
  for (const char* bad : {"1,2", "1,2,3,4", "1,,3", "1,2,", "a,b,c", "1,2,nan", "1,2,inf", ""})
    EXPECT_EQ(ParseValue(bad, &v).message(), "'" + std::string(bad) + "' is not X,Y,Z") << bad;
  EXPECT_EQ(v, Eigen::Vector3d(0.1, -2, 0.3));  // untouched on failure

  Rect r;
  ASSERT_TRUE(ParseValue("10,20,30,40", &r).ok());
  EXPECT_EQ(r.x + r.y + r.width + r.height, 100);
  for (const char* bad : {"1,2,3", "1,2,0,4", "-1,2,3,4", "1,2,3,4.5", "1,2,3,99999999"})
    EXPECT_FALSE(ParseValue(bad, &r).ok()) << bad;

  HostPort hp;
  ASSERT_TRUE(ParseValue("10.0.0.2:7701", &hp).ok());
  EXPECT_EQ(hp.host, "10.0.0.2");
  EXPECT_EQ(hp.port, 7701);
  ASSERT_TRUE(ParseValue("[::1]:80", &hp).ok());
  EXPECT_EQ(hp.host, "::1");
  EXPECT_EQ(hp.ToString(), "[::1]:80");
  EXPECT_EQ(ParseValue("nohostport", &hp).message(), "'nohostport' is not HOST:PORT");
  EXPECT_EQ(ParseValue(":7700", &hp).message(), "':7700' is not HOST:PORT");
  EXPECT_EQ(ParseValue("h:0", &hp).message(), "'h:0': the port must be in [1, 65535]");
  EXPECT_FALSE(ParseValue("h:70000", &hp).ok());
  EXPECT_FALSE(ParseValue("h:x", &hp).ok());

  int i = 0;
  EXPECT_TRUE(ParseValue("+12", &i).ok());
  EXPECT_EQ(i, 12);
  for (const char* bad : {"", " 1", "1 ", "0x10", "1.5", "+-1", "3000000000"})
    EXPECT_FALSE(ParseValue(bad, &i).ok()) << bad;
  int64_t big = 0;
  EXPECT_TRUE(ParseValue("3000000000", &big).ok());
  EXPECT_EQ(big, 3000000000);
  double d = 0;
  EXPECT_TRUE(ParseValue("-.5", &d).ok());
  EXPECT_EQ(d, -0.5);
  EXPECT_EQ(ParseValue("1e999", &d).message(), "'1e999' is not a number");
}

TEST(CliParse, BindsOptionsAndDispatchesTheCommand) {
  Fixture f;
  Result<CommandLine::Parsed> r =
      f.Parse({"--connect", "h:1", "get", "head", "--at=-5", "--json", "--head", "-0.1,0,0.6"});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->help);
  EXPECT_EQ(r->command, "get");
  EXPECT_EQ(f.connect.ToString(), "h:1");
  EXPECT_EQ(f.name, "head");
  EXPECT_EQ(f.at, -5);
  EXPECT_TRUE(f.json);
  EXPECT_EQ(f.head, Eigen::Vector3d(-0.1, 0, 0.6));  // a value may start with '-'
  EXPECT_EQ(f.count, 0);                             // the default stays

  Fixture w;
  r = w.Parse({"watch", "--count", "3"});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->command, "watch");
  EXPECT_EQ(w.count, 3);
  EXPECT_FALSE(w.at.has_value());
  EXPECT_EQ(w.connect.port, 7700);
}

TEST(CliParse, HelpWinsAndBindsNothing) {
  Fixture f;
  Result<CommandLine::Parsed> r = f.Parse({"get", "--json", "--help"});
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->help);
  EXPECT_FALSE(f.json);
  r = f.Parse({"-h"});
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->help);
  const std::string usage = f.cl.Usage();
  EXPECT_EQ(usage.rfind("usage: cvbar-test COMMAND", 0), 0u) << usage;
  for (const char* text : {"get NAME", "--at NS", "--count N", "--rect X,Y,W,H",
                           "image rectangle (required)", "--connect HOST:PORT", "-h, --help"})
    EXPECT_NE(usage.find(text), std::string::npos) << text << "\n" << usage;
}

TEST(CliParse, ErrorsNameTheOption) {
  Fixture f;
  EXPECT_EQ(f.Error({"get", "x", "--frobnicate"}), "--frobnicate: unknown option");
  EXPECT_EQ(f.Error({"--frobnicate=3", "get", "x"}), "--frobnicate: unknown option");
  EXPECT_EQ(f.Error({"--conn", "h:1", "get", "x"}), "--conn: unknown option");  // no guessing
  EXPECT_EQ(f.Error({"get", "x", "--at"}), "--at: needs a value");
  EXPECT_EQ(f.Error({"get", "x", "--at", "--json"}), "--at: needs a value");
  EXPECT_EQ(f.Error({"get", "x", "--at="}), "--at: needs a value");
  EXPECT_EQ(f.Error({"get", "x", "--json=1"}), "--json: takes no value");
  EXPECT_EQ(f.Error({"get", "x", "--at", "soon"}), "--at: 'soon' is not an integer");
  EXPECT_EQ(f.Error({"--head", "1,2", "get", "x"}), "--head: '1,2' is not X,Y,Z");
  EXPECT_EQ(f.Error({"--connect", "nohost", "get", "x"}), "--connect: 'nohost' is not HOST:PORT");
  EXPECT_EQ(f.Error({"get", "x", "--json", "--json"}), "--json: given more than once");
  EXPECT_EQ(f.Error({"get", "x", "--count", "3"}), "--count: not an option of 'get'");
  EXPECT_EQ(f.Error({"teach"}), "--rect: required by 'teach'");
  EXPECT_EQ(f.Error({"teach", "--rect", "1,2,3"}),
            "--rect: '1,2,3' is not X,Y,W,H (pixels, W and H >= 1)");
}

TEST(CliParse, ErrorsNameTheCommandOrArgument) {
  Fixture f;
  EXPECT_EQ(f.Error({}), "missing command");
  EXPECT_EQ(f.Error({"--json"}), "missing command");
  EXPECT_EQ(f.Error({"frobnicate"}), "'frobnicate': unknown command");
  EXPECT_EQ(f.Error({"get"}), "get: missing NAME");
  EXPECT_EQ(f.Error({"get", "a", "b"}), "get: unexpected argument 'b'");
  EXPECT_EQ(f.Error({"watch", "3"}), "watch: unexpected argument '3'");
}

TEST(CliParse, ProgramWithoutCommands) {
  int frames = 1;
  bool skip = true;
  std::string file;
  CommandLine cl("cvbar-one", "One thing.");
  cl.options()
      .Value("frames", &frames, "N", "frames (default 1)")
      .Flag(
          "no-skip", [&] { skip = false; }, "no skipping")
      .Arg("FILE", &file);
  std::vector<const char*> args = {"cvbar-one", "in.yaml", "--frames", "4", "--no-skip"};
  Result<CommandLine::Parsed> r = cl.Parse(static_cast<int>(args.size()), args.data());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->command, "");
  EXPECT_EQ(frames, 4);
  EXPECT_FALSE(skip);
  EXPECT_EQ(file, "in.yaml");
  args = {"cvbar-one", "a", "b"};
  EXPECT_EQ(cl.Parse(3, args.data()).status().message(), "unexpected argument 'b'");
  EXPECT_EQ(cl.Parse(1, args.data()).status().message(), "missing FILE");
  EXPECT_EQ(cl.Usage().rfind("usage: cvbar-one [options] FILE\n", 0), 0u) << cl.Usage();
}

TEST(CliParse, RepeatableOptionSeesEveryValueInOrder) {
  std::vector<std::string> sets;
  bool verbose = false;
  CommandLine cl("cvbar-test", "Tests repeated options.");
  cl.options()
      .Value("set", "KEY=VALUE", "a setting",
             [&sets](const std::string& text) {
               sets.push_back(text);
               return OkStatus();
             })
      .Repeatable()
      .Flag("verbose", &verbose, "more");
  std::vector<const char*> args = {"cvbar-test", "--set", "a=1", "--verbose", "--set=b=2"};
  ASSERT_TRUE(cl.Parse(static_cast<int>(args.size()), args.data()).ok());
  EXPECT_EQ(sets, (std::vector<std::string>{"a=1", "b=2"}));
  // Only the option declared Repeatable() may come twice.
  args = {"cvbar-test", "--verbose", "--verbose"};
  EXPECT_EQ(cl.Parse(static_cast<int>(args.size()), args.data()).status().message(),
            "--verbose: given more than once");
}

TEST(CliParseOrExit, HelpExitsZeroAndErrorsExitTwoWithOneLine) {
  Fixture f;
  std::vector<const char*> help = {"cvbar-test", "--help"};
  testing::internal::CaptureStdout();
  EXPECT_EQ(f.cl.ParseOrExit(2, help.data()), 0);
  EXPECT_EQ(testing::internal::GetCapturedStdout(), f.cl.Usage());

  std::vector<const char*> bad = {"cvbar-test", "get", "x", "--frobnicate"};
  testing::internal::CaptureStderr();
  EXPECT_EQ(f.cl.ParseOrExit(4, bad.data()), 2);
  EXPECT_EQ(testing::internal::GetCapturedStderr(),
            "cvbar-test: --frobnicate: unknown option (see --help)\n");

  std::vector<const char*> good = {"cvbar-test", "watch"};
  std::string command;
  EXPECT_EQ(f.cl.ParseOrExit(2, good.data(), &command), std::nullopt);
  EXPECT_EQ(command, "watch");
}

}  // namespace
}  // namespace cvbar::cli
