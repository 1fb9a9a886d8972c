// V4L2 controls without a camera (none exists on the build machine): the
// table built from VIDIOC_QUERYCTRL / VIDIOC_QUERYMENU answers as a driver
// fills them, the value checks made before any ioctl, the errno mapping,
// the order the configured controls are applied in, and the device calls
// on what is not a camera.
#include "server/sources/v4l2_controls.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <cstring>

#include "server/sources/frame_source.h"

namespace cvbar {
namespace {

v4l2_queryctrl Query(uint32_t id, uint32_t type, const char* label, int32_t min, int32_t max,
                     int32_t step, int32_t def, uint32_t flags = 0) {
  v4l2_queryctrl q{};
  q.id = id;
  q.type = type;
  std::strncpy(reinterpret_cast<char*>(q.name), label, sizeof(q.name));
  q.minimum = min;
  q.maximum = max;
  q.step = step;
  q.default_value = def;
  q.flags = flags;
  return q;
}

TEST(V4l2Controls, NamesAndIdsRoundTrip) {
  for (const V4l2ControlName& n : kV4l2ControlNames) {
    EXPECT_EQ(V4l2ControlIdOf(n.name), n.id) << n.name;
    EXPECT_EQ(V4l2ControlNameOf(n.id), n.name);
  }
  EXPECT_EQ(V4l2ControlIdOf("exposure_absolute"), uint32_t{V4L2_CID_EXPOSURE_ABSOLUTE});
  EXPECT_EQ(V4l2ControlIdOf("Exposure (Absolute)"), 0u);  // the driver's label is not a name
  EXPECT_EQ(V4l2ControlNameOf(V4L2_CID_HUE), "");
  EXPECT_NE(V4l2ControlNameList().find("white_balance_temperature"), std::string::npos);
}

TEST(V4l2Controls, TableFromAQueryAnswer) {
  // As uvcvideo answers for a Logitech C920's exposure (the label unterminated).
  v4l2_queryctrl q = Query(V4L2_CID_EXPOSURE_ABSOLUTE, V4L2_CTRL_TYPE_INTEGER, "", 3, 2047, 1, 250,
                           V4L2_CTRL_FLAG_INACTIVE);
  std::memset(q.name, 'E', sizeof(q.name));
  std::optional<V4l2Control> c = ControlFromQuery(q);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->name, "exposure_absolute");
  EXPECT_EQ(c->label, std::string(sizeof(q.name), 'E'));
  EXPECT_EQ(c->type, V4l2ControlType::kInteger);
  EXPECT_EQ(c->minimum, 3);
  EXPECT_EQ(c->maximum, 2047);
  EXPECT_EQ(c->step, 1);
  EXPECT_EQ(c->default_value, 250);
  EXPECT_EQ(c->value, 250);
  EXPECT_TRUE(c->inactive);
  EXPECT_FALSE(c->read_only);

  const std::optional<V4l2Control> wb = ControlFromQuery(Query(
      V4L2_CID_AUTO_WHITE_BALANCE, V4L2_CTRL_TYPE_BOOLEAN, "White Balance, Auto", 0, 1, 1, 1));
  ASSERT_TRUE(wb);
  EXPECT_EQ(wb->name, "white_balance_auto");
  EXPECT_EQ(wb->label, "White Balance, Auto");
  EXPECT_STREQ(V4l2ControlTypeName(wb->type), "boolean");

  // A step of 0 (some drivers' menus) is read as 1; GRABBED is read-only.
  const std::optional<V4l2Control> grabbed = ControlFromQuery(
      Query(V4L2_CID_GAIN, V4L2_CTRL_TYPE_INTEGER, "Gain", 0, 255, 0, 0, V4L2_CTRL_FLAG_GRABBED));
  ASSERT_TRUE(grabbed);
  EXPECT_EQ(grabbed->step, 1);
  EXPECT_TRUE(grabbed->read_only);

  // Not kept: disabled, not an operator's control, not a dial.
  EXPECT_FALSE(ControlFromQuery(
      Query(V4L2_CID_GAIN, V4L2_CTRL_TYPE_INTEGER, "Gain", 0, 255, 1, 0, V4L2_CTRL_FLAG_DISABLED)));
  EXPECT_FALSE(
      ControlFromQuery(Query(V4L2_CID_HUE, V4L2_CTRL_TYPE_INTEGER, "Hue", -180, 180, 1, 0)));
  EXPECT_FALSE(ControlFromQuery(
      Query(V4L2_CID_CAMERA_CLASS, V4L2_CTRL_TYPE_CTRL_CLASS, "Camera Controls", 0, 0, 0, 0)));
  EXPECT_FALSE(ControlFromQuery(
      Query(V4L2_CID_BRIGHTNESS, V4L2_CTRL_TYPE_INTEGER64, "Brightness", 0, 255, 1, 128)));
}

TEST(V4l2Controls, MenuItemsFromQueryAnswers) {
  V4l2Control menu = *ControlFromQuery(
      Query(V4L2_CID_EXPOSURE_AUTO, V4L2_CTRL_TYPE_MENU, "Auto Exposure", 0, 3, 1, 3));
  v4l2_querymenu q{};
  q.id = V4L2_CID_EXPOSURE_AUTO;
  q.index = 1;
  std::strncpy(reinterpret_cast<char*>(q.name), "Manual Mode", sizeof(q.name));
  const V4l2MenuItem item = MenuItemFromQuery(menu, q);
  EXPECT_EQ(item.index, 1);
  EXPECT_EQ(item.name, "Manual Mode");

  V4l2Control imenu = *ControlFromQuery(
      Query(V4L2_CID_POWER_LINE_FREQUENCY, V4L2_CTRL_TYPE_INTEGER_MENU, "Mains", 0, 2, 1, 1));
  v4l2_querymenu iq{};
  iq.index = 2;
  iq.value = 60;
  EXPECT_EQ(MenuItemFromQuery(imenu, iq).name, "60");
}

TEST(V4l2Controls, ValuesAreCheckedBeforeTheIoctl) {
  V4l2Control gain =
      *ControlFromQuery(Query(V4L2_CID_GAIN, V4L2_CTRL_TYPE_INTEGER, "Gain", 0, 255, 1, 0));
  EXPECT_TRUE(CheckControlValue(gain, 0, "/dev/video0").ok());
  EXPECT_TRUE(CheckControlValue(gain, 255, "/dev/video0").ok());
  Status st = CheckControlValue(gain, 300, "/dev/video0");
  EXPECT_EQ(st.code(), StatusCode::kOutOfRange);
  EXPECT_EQ(st.message(), "/dev/video0: control gain: must be in [0, 255], not 300");
  EXPECT_EQ(CheckControlValue(gain, -1, "/dev/video0").code(), StatusCode::kOutOfRange);

  // Off the step, counted from the minimum.
  V4l2Control wb = *ControlFromQuery(Query(V4L2_CID_WHITE_BALANCE_TEMPERATURE,
                                           V4L2_CTRL_TYPE_INTEGER, "WB", 2800, 6500, 10, 4000));
  EXPECT_TRUE(CheckControlValue(wb, 2810, "/dev/video2").ok());
  EXPECT_EQ(CheckControlValue(wb, 2815, "/dev/video2").message(),
            "/dev/video2: control white_balance_temperature: must be in [2800, 6500] in steps of "
            "10 from the minimum, not 2815");

  V4l2Control flag = *ControlFromQuery(
      Query(V4L2_CID_AUTO_WHITE_BALANCE, V4L2_CTRL_TYPE_BOOLEAN, "WB auto", 0, 1, 1, 1));
  EXPECT_TRUE(CheckControlValue(flag, 1, "d").ok());
  EXPECT_EQ(CheckControlValue(flag, 2, "d").message(),
            "d: control white_balance_auto: must be 0 or 1, not 2");

  // A menu's value must be one the driver offers (uvcvideo: 1 and 3 only).
  V4l2Control menu = *ControlFromQuery(
      Query(V4L2_CID_EXPOSURE_AUTO, V4L2_CTRL_TYPE_MENU, "Auto Exposure", 0, 3, 1, 3));
  menu.menu = {{1, "Manual Mode"}, {3, "Aperture Priority Mode"}};
  EXPECT_TRUE(CheckControlValue(menu, 1, "d").ok());
  EXPECT_EQ(CheckControlValue(menu, 2, "d").message(),
            "d: control exposure_auto: 2 is not an item of its menu (1 Manual Mode, 3 Aperture "
            "Priority Mode)");

  gain.read_only = true;
  EXPECT_EQ(CheckControlValue(gain, 10, "d").code(), StatusCode::kFailedPrecondition);
}

TEST(V4l2Controls, DriverErrorsAreMappedToOneLine) {
  const Status busy = ControlErrnoStatus(EBUSY, "/dev/video0", "gain", "set");
  EXPECT_EQ(busy.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(busy.message(),
            "/dev/video0: control gain: busy (another application holds this function): Device "
            "or resource busy");
  const Status inactive = ControlErrnoStatus(EACCES, "/dev/video0", "exposure_absolute", "set");
  EXPECT_EQ(inactive.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(inactive.message().find("is its automatic mode on?"), std::string::npos);
  EXPECT_EQ(ControlErrnoStatus(EINVAL, "d", "gain", "set").code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ControlErrnoStatus(ERANGE, "d", "gain", "set").code(), StatusCode::kInvalidArgument);
  const Status gone = ControlErrnoStatus(ENODEV, "d", "gain", "read");
  EXPECT_EQ(gone.code(), StatusCode::kUnavailable);
  EXPECT_EQ(gone.message(), "d: control gain: cannot read it (unplugged?): No such device");
}

TEST(V4l2Controls, AutomaticModesAreAppliedBeforeTheirValues) {
  // A map orders by name: exposure_absolute before exposure_auto.
  const std::map<std::string, int64_t> controls = {
      {"exposure_absolute", 156}, {"exposure_auto", 1}, {"white_balance_temperature", 4500},
      {"white_balance_auto", 0},  {"gain", 10},         {"no_such_control", 1}};
  const std::vector<std::pair<std::string, int64_t>> order = InApplyOrder(controls);
  ASSERT_EQ(order.size(), 5u);
  EXPECT_EQ(order[0].first, "exposure_auto");
  EXPECT_EQ(order[1].first, "exposure_absolute");
  EXPECT_EQ(order[1].second, 156);
  EXPECT_EQ(order[2].first, "gain");
  EXPECT_EQ(order[3].first, "white_balance_auto");
  EXPECT_EQ(order[4].first, "white_balance_temperature");
}

TEST(V4l2Controls, DevicesThatAreNotCamerasFailNamingThePath) {
  Result<std::vector<V4l2Control>> missing = ListV4l2Controls("/dev/video-nonexistent");
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(missing.status().message(),
            "/dev/video-nonexistent: cannot open: No such file or directory");
  Result<V4l2Control> null = SetV4l2Control("/dev/null", "gain", 1);
  EXPECT_EQ(null.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(null.status().message(),
            "/dev/null: not a V4L2 device: Inappropriate ioctl for device");
  // An unknown name is refused before the device is asked.
  std::vector<std::string> refused;
  Status st = ApplyV4l2Controls(-1, "/dev/video0", {{"exposure", 5}}, &refused);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("/dev/video0: control exposure: unknown (known: exposure_auto"),
            std::string::npos)
      << st.message();
  EXPECT_TRUE(refused.empty());
}

TEST(V4l2Controls, ConfigCheckRefusesUnknownNamesAndWideValues) {
  SourceConfig c;
  c.kind = "v4l2";
  c.cameras.resize(2);
  c.cameras[0].device = "/dev/video0";
  c.cameras[1].device = "/dev/video1";
  c.cameras[1].controls = {{"gain", 10}, {"exposure_absolute", 156}};
  EXPECT_TRUE(c.Check().ok()) << c.Check().message();
  c.cameras[1].controls["exposure"] = 1;
  EXPECT_NE(c.Check().message().find(
                "source.cameras[1].controls.exposure: unknown control (known: exposure_auto, "),
            std::string::npos)
      << c.Check().message();
  c.cameras[1].controls.erase("exposure");
  c.cameras[1].controls["gain"] = int64_t{1} << 40;
  EXPECT_EQ(c.Check().message(),
            "source.cameras[1].controls.gain: must be a 32-bit integer (V4L2 control values "
            "are), not 1099511627776");
}

}  // namespace
}  // namespace cvbar
