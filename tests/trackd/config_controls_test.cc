// source.cameras[i].controls: read from the config file, its errors named,
// written back by --print-config to the same values, and stored into a
// config file by StoreCameraControl (the console's live control changes),
// whose rewrite must read back before it replaces the file.
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>

#include "server/trackd/config.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

constexpr char kTwoCameras[] =
    "source:\n"
    "  kind: v4l2\n"
    "  cameras:\n"
    "    - {name: left, device: /dev/video0, controls: {exposure_absolute: 156, gain: 10}}\n"
    "    - {name: right, device: /dev/video2}\n";

std::string ErrorOf(const std::string& yaml) {
  Result<DaemonConfig> c = ParseConfig(yaml, "test.yaml");
  return c.ok() ? "OK" : c.status().message();
}

std::string Camera0(const std::string& controls) {
  return "source: {kind: v4l2, cameras: [{device: /dev/video0, controls: " + controls + "}]}\n";
}

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

TEST(ConfigControls, AreReadByName) {
  Result<DaemonConfig> c = ParseConfig(kTwoCameras, "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_EQ(c->source.cameras.size(), 2u);
  const std::map<std::string, int64_t> want = {{"exposure_absolute", 156}, {"gain", 10}};
  EXPECT_EQ(c->source.cameras[0].controls, want);
  EXPECT_TRUE(c->source.cameras[1].controls.empty());
  EXPECT_EQ(ErrorOf(Camera0("{}")), "OK");
}

TEST(ConfigControls, ErrorsNameTheCameraAndTheControl) {
  EXPECT_EQ(ErrorOf(Camera0("{gain: lots}")),
            "test.yaml: source.cameras[0].controls.gain: expected an integer");
  EXPECT_EQ(ErrorOf(Camera0("{gain: 1.5}")),
            "test.yaml: source.cameras[0].controls.gain: expected an integer");
  EXPECT_EQ(ErrorOf(Camera0("[gain, 10]")),
            "test.yaml: source.cameras[0].controls: expected a mapping of name: integer");
  EXPECT_EQ(ErrorOf(Camera0("{exposure: 100}"))
                .rfind("test.yaml: source.cameras[0].controls.exposure: unknown control (known: "
                       "exposure_auto, exposure_auto_priority, exposure_absolute, gain, ",
                       0),
            0u)
      << ErrorOf(Camera0("{exposure: 100}"));
  EXPECT_EQ(ErrorOf(Camera0("{gain: 4294967296}")),
            "test.yaml: source.cameras[0].controls.gain: must be a 32-bit integer (V4L2 control "
            "values are), not 4294967296");
}

TEST(ConfigControls, PrintConfigWritesThemBack) {
  Result<DaemonConfig> c = ParseConfig(kTwoCameras, "test.yaml");
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  const std::string text = ConfigYaml(*c);
  EXPECT_NE(text.find("controls: {exposure_absolute: 156, gain: 10}"), std::string::npos) << text;
  Result<DaemonConfig> back = ParseConfig(text, "printed.yaml");
  ASSERT_TRUE(back.ok()) << back.status().ToString() << "\n" << text;
  ASSERT_EQ(back->source.cameras.size(), 2u);
  EXPECT_EQ(back->source.cameras[0].controls, c->source.cameras[0].controls);
  EXPECT_TRUE(back->source.cameras[1].controls.empty());
  EXPECT_EQ(ConfigYaml(*back), text);
}

TEST(ConfigControls, StoringAControlRewritesOnlyThatCamera) {
  testing_util::TempDir dir;
  const std::string path = dir / "trackd.yaml";
  std::ofstream(path) << kTwoCameras;
  ASSERT_TRUE(StoreCameraControl(path, 0, "gain", 42).ok());
  ASSERT_TRUE(StoreCameraControl(path, 1, "white_balance_auto", 0).ok());
  ASSERT_TRUE(StoreCameraControl(path, 1, "white_balance_temperature", 4500).ok());
  Result<DaemonConfig> back = LoadConfig(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const std::map<std::string, int64_t> left = {{"exposure_absolute", 156}, {"gain", 42}};
  const std::map<std::string, int64_t> right = {{"white_balance_auto", 0},
                                                {"white_balance_temperature", 4500}};
  EXPECT_EQ(back->source.cameras[0].controls, left);
  EXPECT_EQ(back->source.cameras[1].controls, right);
  EXPECT_EQ(back->source.cameras[0].name, "left");
  EXPECT_EQ(back->source.cameras[1].device, "/dev/video2");
}

TEST(ConfigControls, AStoreThatCannotBeMadeLeavesTheFile) {
  testing_util::TempDir dir;
  const std::string path = dir / "trackd.yaml";
  std::ofstream(path) << kTwoCameras;
  const Status missing = StoreCameraControl(path, 2, "gain", 1);
  EXPECT_EQ(missing.code(), StatusCode::kNotFound);
  EXPECT_EQ(missing.message(), path + ": source.cameras[2]: not in the file");
  // What LoadConfig refuses is never written.
  const Status unknown = StoreCameraControl(path, 0, "zoom", 1);
  EXPECT_EQ(unknown.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.message().find("source.cameras[0].controls.zoom: unknown control"),
            std::string::npos)
      << unknown.message();
  EXPECT_EQ(Slurp(path), kTwoCameras);
  // A file without cameras (the synthetic default) has nothing to store into.
  const std::string synthetic = dir / "synthetic.yaml";
  std::ofstream(synthetic) << EmbeddedDefaultConfigYaml();
  EXPECT_EQ(StoreCameraControl(synthetic, 0, "gain", 1).code(), StatusCode::kNotFound);
  EXPECT_EQ(Slurp(synthetic), EmbeddedDefaultConfigYaml());
  EXPECT_EQ(StoreCameraControl(dir / "absent.yaml", 0, "gain", 1).code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace cvbar
