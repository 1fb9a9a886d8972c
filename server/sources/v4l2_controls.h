// V4L2 controls of a capture device: the ones an operator sets on a
// tracking camera (exposure, gain, white balance, brightness, mains
// frequency), listed with their ranges and current values, read and set by
// name through the real V4L2 API (VIDIOC_QUERYCTRL with
// V4L2_CTRL_FLAG_NEXT_CTRL, VIDIOC_QUERYMENU, VIDIOC_G_CTRL, VIDIOC_S_CTRL;
// libv4l2's v4l2_ioctl, so libv4l's emulated controls appear too).
//
// Names are cvbar's, fixed by kV4l2ControlNames below (the config key
// `source.cameras[i].controls` and the console use them), not the driver's
// labels, which differ between kernels ("Exposure (Absolute)" became
// "Exposure Time, Absolute"). A device lists only those of them it has.
//
// V4L2 lets any process set controls on a second file descriptor while
// another streams from the device, so the functions taking a path open it
// themselves (without touching its format or buffers) and close it again:
// the console sets the exposure of a camera the daemon is capturing from.
//
// Every value is checked against the device's range, step and menu before
// the ioctl; errors are one line naming the device and the control:
//   "/dev/video0: control gain: must be in [0, 255] in steps of 1, not 300"
//   "/dev/video0: control exposure_absolute: refused (inactive or read-only:
//    is exposure_auto automatic?): Permission denied"
// The codes: NOT_FOUND (no such device, the device lacks the control),
// OUT_OF_RANGE (value outside the range, off the step, not a menu item),
// INVALID_ARGUMENT (unknown name; the driver's EINVAL, ERANGE), FAILED_PRECONDITION
// (EBUSY: another application holds the function; EACCES: read-only or
// inactive; not a V4L2 device), UNAVAILABLE (ENODEV, EIO: unplugged).
//
//   CVBAR_ASSIGN_OR_RETURN(std::vector<V4l2Control> list, ListV4l2Controls("/dev/video0"));
//   CVBAR_ASSIGN_OR_RETURN(V4l2Control now, SetV4l2Control("/dev/video0", "gain", 10));
//
// The pure functions (names, ControlFromQuery, CheckControlValue,
// ControlErrnoStatus, InApplyOrder) carry the logic tested without a device.
#pragma once

#include <linux/videodev2.h>

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

// The controls cvbar knows, in the order they are applied: each automatic
// mode before the manual value it governs (exposure_auto before
// exposure_absolute), since a driver refuses a manual value while its
// automatic mode is on.
struct V4l2ControlName {
  const char* name;
  uint32_t id;
};
inline constexpr V4l2ControlName kV4l2ControlNames[] = {
    {"exposure_auto", V4L2_CID_EXPOSURE_AUTO},  // menu: 1 manual, 3 aperture priority (UVC)
    {"exposure_auto_priority", V4L2_CID_EXPOSURE_AUTO_PRIORITY},  // may lower the frame rate
    {"exposure_absolute", V4L2_CID_EXPOSURE_ABSOLUTE},            // units of 100 us
    {"gain", V4L2_CID_GAIN},
    {"white_balance_auto", V4L2_CID_AUTO_WHITE_BALANCE},
    {"white_balance_temperature", V4L2_CID_WHITE_BALANCE_TEMPERATURE},  // kelvin
    {"brightness", V4L2_CID_BRIGHTNESS},
    {"power_line_frequency", V4L2_CID_POWER_LINE_FREQUENCY},  // menu: 0 off, 1 50 Hz, 2 60 Hz
};

// cvbar's name of a control id ("" when cvbar does not keep it), and back (0).
std::string V4l2ControlNameOf(uint32_t id);
uint32_t V4l2ControlIdOf(const std::string& name);
// "exposure_auto, exposure_auto_priority, ..." for error messages.
std::string V4l2ControlNameList();

enum class V4l2ControlType { kInteger, kBoolean, kMenu, kIntegerMenu };
const char* V4l2ControlTypeName(
    V4l2ControlType type);  // "integer", "boolean", "menu", "integer_menu"

struct V4l2MenuItem {
  int64_t index = 0;  // the control's value
  std::string name;   // menu: the driver's label; integer menu: the number ("50")
};

struct V4l2Control {
  std::string name;   // cvbar's: "exposure_absolute"
  std::string label;  // the driver's: "Exposure (Absolute)"
  uint32_t id = 0;
  V4l2ControlType type = V4l2ControlType::kInteger;
  int64_t minimum = 0, maximum = 0, step = 1, default_value = 0;
  int64_t value = 0;               // current (the default when write-only)
  bool read_only = false;          // V4L2_CTRL_FLAG_READ_ONLY (or GRABBED: busy while streaming)
  bool inactive = false;           // V4L2_CTRL_FLAG_INACTIVE: its automatic mode rules now
  std::vector<V4l2MenuItem> menu;  // menus: the items the driver offers (indices may skip)
};

// The control a VIDIOC_QUERYCTRL answer describes, if cvbar keeps it: one of
// kV4l2ControlNames, not disabled, of a type above. Value and menu are left
// empty (the device fills them).
std::optional<V4l2Control> ControlFromQuery(const v4l2_queryctrl& query);
// A VIDIOC_QUERYMENU answer as an item of `control`'s menu.
V4l2MenuItem MenuItemFromQuery(const V4l2Control& control, const v4l2_querymenu& query);

// OK when `value` may be written: not read-only, inside [minimum, maximum],
// on the step from minimum, 0 or 1 for a boolean, an offered item for a
// menu. OUT_OF_RANGE / FAILED_PRECONDITION naming device and control.
Status CheckControlValue(const V4l2Control& control, int64_t value, const std::string& device);
// The status of a failed control ioctl (`errno` `err`) on `device`'s
// `control`; `what` is "set" or "read".
Status ControlErrnoStatus(int err, const std::string& device, const std::string& control,
                          const std::string& what);
// The named values in kV4l2ControlNames order (automatic modes first);
// unknown names are left out (the config check refuses them).
std::vector<std::pair<std::string, int64_t>> InApplyOrder(
    const std::map<std::string, int64_t>& controls);

// --- On a device -----------------------------------------------------------

// v4l2_ioctl, retried on EINTR (shared with v4l2_camera.cc).
int V4l2Ioctl(int fd, unsigned long request, void* arg);  // NOLINT(runtime/int): ioctl's type
// v4l2_open(O_RDWR | O_NONBLOCK | O_CLOEXEC): the descriptor, or NOT_FOUND
// (ENOENT), PERMISSION_DENIED (EACCES), FAILED_PRECONDITION (not a V4L2
// device), UNAVAILABLE, as "/dev/video7: cannot open: No such file or directory".
Result<int> OpenV4l2Device(const std::string& device);

// The kept controls of an open device, with current values and menus.
Result<std::vector<V4l2Control>> ListV4l2Controls(int fd, const std::string& device);
// Checks `value` against what the device says of `name`, sets it, reads it
// back: the control as it is now.
Result<V4l2Control> SetV4l2Control(int fd, const std::string& device, const std::string& name,
                                   int64_t value);

// The same, opening and closing the device path.
Result<std::vector<V4l2Control>> ListV4l2Controls(const std::string& device);
Result<V4l2Control> SetV4l2Control(const std::string& device, const std::string& name,
                                   int64_t value);

// A camera's configured controls (source.cameras[i].controls) on an open
// device, automatic modes first. A name the device lacks, or a value
// outside its range, fails (the config does not fit the camera); a value
// the driver refuses (EBUSY, EACCES, EIO...) is added to `refused` as one
// line and the rest are still applied.
Status ApplyV4l2Controls(int fd, const std::string& device,
                         const std::map<std::string, int64_t>& controls,
                         std::vector<std::string>* refused);

}  // namespace cvbar
