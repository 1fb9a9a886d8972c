// The V4L2 controls cvbar keeps: names, the table built from
// VIDIOC_QUERYCTRL / VIDIOC_QUERYMENU, value checks, and getting and setting
// them on a device (v4l2_controls.h).
#include "server/sources/v4l2_controls.h"

#include <fcntl.h>
#include <libv4l2.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

namespace cvbar {

std::string V4l2ControlNameOf(uint32_t id) {
  for (const V4l2ControlName& n : kV4l2ControlNames)
    if (n.id == id) return n.name;
  return "";
}

uint32_t V4l2ControlIdOf(const std::string& name) {
  for (const V4l2ControlName& n : kV4l2ControlNames)
    if (name == n.name) return n.id;
  return 0;
}

std::string V4l2ControlNameList() {
  std::string s;
  for (const V4l2ControlName& n : kV4l2ControlNames)
    s += (s.empty() ? "" : ", ") + std::string(n.name);
  return s;
}

const char* V4l2ControlTypeName(V4l2ControlType type) {
  switch (type) {
    case V4l2ControlType::kInteger:
      return "integer";
    case V4l2ControlType::kBoolean:
      return "boolean";
    case V4l2ControlType::kMenu:
      return "menu";
    case V4l2ControlType::kIntegerMenu:
      return "integer_menu";
  }
  return "integer";
}

std::optional<V4l2Control> ControlFromQuery(const v4l2_queryctrl& query) {
  if (query.flags & V4L2_CTRL_FLAG_DISABLED) return std::nullopt;
  V4l2Control c;
  c.id = query.id;
  c.name = V4l2ControlNameOf(query.id);
  if (c.name.empty()) return std::nullopt;
  switch (query.type) {
    case V4L2_CTRL_TYPE_INTEGER:
      c.type = V4l2ControlType::kInteger;
      break;
    case V4L2_CTRL_TYPE_BOOLEAN:
      c.type = V4l2ControlType::kBoolean;
      break;
    case V4L2_CTRL_TYPE_MENU:
      c.type = V4l2ControlType::kMenu;
      break;
    case V4L2_CTRL_TYPE_INTEGER_MENU:
      c.type = V4l2ControlType::kIntegerMenu;
      break;
    default:
      return std::nullopt;  // buttons, strings, 64-bit, compound: not an operator's dial
  }
  // The label is a fixed array that need not be terminated.
  const char* label = reinterpret_cast<const char*>(query.name);
  c.label.assign(label, strnlen(label, sizeof(query.name)));
  c.minimum = query.minimum;
  c.maximum = query.maximum;
  c.step = query.step > 0 ? query.step : 1;  // menus report 1, some drivers 0
  c.default_value = query.default_value;
  c.value = query.default_value;
  c.read_only = (query.flags & (V4L2_CTRL_FLAG_READ_ONLY | V4L2_CTRL_FLAG_GRABBED)) != 0;
  c.inactive = (query.flags & V4L2_CTRL_FLAG_INACTIVE) != 0;
  return c;
}

V4l2MenuItem MenuItemFromQuery(const V4l2Control& control, const v4l2_querymenu& query) {
  V4l2MenuItem item;
  item.index = query.index;
  if (control.type == V4l2ControlType::kIntegerMenu) {
    item.name = std::to_string(query.value);
  } else {
    const char* name = reinterpret_cast<const char*>(query.name);
    item.name.assign(name, strnlen(name, sizeof(query.name)));
  }
  return item;
}

Status CheckControlValue(const V4l2Control& c, int64_t value, const std::string& device) {
  const std::string where = device + ": control " + c.name;
  if (c.read_only) return FailedPrecondition(where + ": read-only (or busy while streaming)");
  if (c.type == V4l2ControlType::kBoolean && value != 0 && value != 1)
    return OutOfRange(where + ": must be 0 or 1, not " + std::to_string(value));
  if (value < c.minimum || value > c.maximum || (value - c.minimum) % c.step != 0) {
    std::string range = "[" + std::to_string(c.minimum) + ", " + std::to_string(c.maximum) + "]";
    if (c.step != 1) range += " in steps of " + std::to_string(c.step) + " from the minimum";
    return OutOfRange(where + ": must be in " + range + ", not " + std::to_string(value));
  }
  if (c.type == V4l2ControlType::kMenu || c.type == V4l2ControlType::kIntegerMenu) {
    std::string items;
    for (const V4l2MenuItem& m : c.menu) {
      if (m.index == value) return OkStatus();
      items += (items.empty() ? "" : ", ") + std::to_string(m.index) + " " + m.name;
    }
    return OutOfRange(where + ": " + std::to_string(value) + " is not an item of its menu (" +
                      items + ")");
  }
  return OkStatus();
}

Status ControlErrnoStatus(int err, const std::string& device, const std::string& control,
                          const std::string& what) {
  const std::string where = device + ": control " + control + ": ";
  const std::string why = std::strerror(err);
  switch (err) {
    case EINVAL:
      return InvalidArgument(where + "the driver refused to " + what + " it: " + why);
    case ERANGE:
      return InvalidArgument(where + "the driver says the value is out of range: " + why);
    case EBUSY:
      return FailedPrecondition(where + "busy (another application holds this function): " + why);
    case EACCES:
      return FailedPrecondition(
          where + "refused (inactive or read-only: is its automatic mode on?): " + why);
    default:
      return Unavailable(where + "cannot " + what + " it (unplugged?): " + why);
  }
}

std::vector<std::pair<std::string, int64_t>> InApplyOrder(
    const std::map<std::string, int64_t>& controls) {
  std::vector<std::pair<std::string, int64_t>> ordered;
  for (const V4l2ControlName& n : kV4l2ControlNames) {
    auto it = controls.find(n.name);
    if (it != controls.end()) ordered.emplace_back(it->first, it->second);
  }
  return ordered;
}

// --- On a device -----------------------------------------------------------

int V4l2Ioctl(int fd, unsigned long request, void* arg) {  // NOLINT(runtime/int)
  int r;
  do {
    r = v4l2_ioctl(fd, request, arg);
  } while (r == -1 && errno == EINTR);
  return r;
}

Result<int> OpenV4l2Device(const std::string& device) {
  const int fd = v4l2_open(device.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd >= 0) return fd;
  const int err = errno;
  if (err == ENOTTY)  // libv4l2 refuses what answers no VIDIOC_QUERYCAP
    return FailedPrecondition(device + ": not a V4L2 device: " + std::strerror(err));
  const StatusCode code = err == ENOENT   ? StatusCode::kNotFound
                          : err == EACCES ? StatusCode::kPermissionDenied
                                          : StatusCode::kUnavailable;
  return Status(code, device + ": cannot open: " + std::strerror(err));
}

namespace {

// The current value and the menu of c, from the device.
Status FillFromDevice(int fd, const std::string& device, V4l2Control* c) {
  if (c->type == V4l2ControlType::kMenu || c->type == V4l2ControlType::kIntegerMenu) {
    c->menu.clear();
    // Drivers skip indices they do not offer (EINVAL); the range is a
    // handful (exposure_auto: 0..3).
    for (int64_t i = std::max<int64_t>(c->minimum, 0); i <= c->maximum && i - c->minimum < 64;
         ++i) {
      v4l2_querymenu q{};
      q.id = c->id;
      q.index = static_cast<uint32_t>(i);
      if (V4l2Ioctl(fd, VIDIOC_QUERYMENU, &q) == 0) c->menu.push_back(MenuItemFromQuery(*c, q));
    }
  }
  v4l2_control ctrl{};
  ctrl.id = c->id;
  if (V4l2Ioctl(fd, VIDIOC_G_CTRL, &ctrl) == 0) {
    c->value = ctrl.value;
  } else if (errno != EACCES) {  // EACCES: write-only, the default stands
    return ControlErrnoStatus(errno, device, c->name, "read");
  }
  return OkStatus();
}

}  // namespace

Result<std::vector<V4l2Control>> ListV4l2Controls(int fd, const std::string& device) {
  std::vector<V4l2Control> controls;
  bool enumerated = false;
  v4l2_queryctrl q{};
  q.id = V4L2_CTRL_FLAG_NEXT_CTRL;
  // Every control of every class, in the driver's order (bounded: a driver
  // that never ends its list is not believed past 1024 controls).
  for (int n = 0; n < 1024 && V4l2Ioctl(fd, VIDIOC_QUERYCTRL, &q) == 0; ++n) {
    enumerated = true;
    if (std::optional<V4l2Control> c = ControlFromQuery(q)) controls.push_back(*c);
    q.id |= V4L2_CTRL_FLAG_NEXT_CTRL;
  }
  if (!enumerated) {  // an old driver without NEXT_CTRL: ask for each id
    for (const V4l2ControlName& n : kV4l2ControlNames) {
      v4l2_queryctrl one{};
      one.id = n.id;
      if (V4l2Ioctl(fd, VIDIOC_QUERYCTRL, &one) != 0) continue;
      if (std::optional<V4l2Control> c = ControlFromQuery(one)) controls.push_back(*c);
    }
  }
  // Listed in cvbar's order, whatever the driver's.
  std::sort(controls.begin(), controls.end(), [](const V4l2Control& a, const V4l2Control& b) {
    auto rank = [](uint32_t id) {
      int i = 0;
      for (const V4l2ControlName& n : kV4l2ControlNames) {
        if (n.id == id) return i;
        ++i;
      }
      return i;
    };
    return rank(a.id) < rank(b.id);
  });
  for (V4l2Control& c : controls) CVBAR_RETURN_IF_ERROR(FillFromDevice(fd, device, &c));
  return controls;
}

Result<V4l2Control> SetV4l2Control(int fd, const std::string& device, const std::string& name,
                                   int64_t value) {
  if (V4l2ControlIdOf(name) == 0)
    return InvalidArgument(device + ": control " + name +
                           ": unknown (known: " + V4l2ControlNameList() + ")");
  CVBAR_ASSIGN_OR_RETURN(std::vector<V4l2Control> list, ListV4l2Controls(fd, device));
  auto it =
      std::find_if(list.begin(), list.end(), [&](const V4l2Control& c) { return c.name == name; });
  if (it == list.end()) {
    std::string has;
    for (const V4l2Control& c : list) has += (has.empty() ? "" : ", ") + c.name;
    return NotFound(device + ": control " + name + ": the device has no such control (it has: " +
                    (has.empty() ? "none" : has) + ")");
  }
  CVBAR_RETURN_IF_ERROR(CheckControlValue(*it, value, device));
  v4l2_control ctrl{};
  ctrl.id = it->id;
  ctrl.value = static_cast<int32_t>(value);  // in range: the range is 32-bit
  if (V4l2Ioctl(fd, VIDIOC_S_CTRL, &ctrl) != 0)
    return ControlErrnoStatus(errno, device, name, "set");
  V4l2Control now = *it;
  CVBAR_RETURN_IF_ERROR(FillFromDevice(fd, device, &now));  // the driver may round
  return now;
}

Result<std::vector<V4l2Control>> ListV4l2Controls(const std::string& device) {
  CVBAR_ASSIGN_OR_RETURN(const int fd, OpenV4l2Device(device));
  Result<std::vector<V4l2Control>> list = ListV4l2Controls(fd, device);
  v4l2_close(fd);
  return list;
}

Result<V4l2Control> SetV4l2Control(const std::string& device, const std::string& name,
                                   int64_t value) {
  CVBAR_ASSIGN_OR_RETURN(const int fd, OpenV4l2Device(device));
  Result<V4l2Control> now = SetV4l2Control(fd, device, name, value);
  v4l2_close(fd);
  return now;
}

Status ApplyV4l2Controls(int fd, const std::string& device,
                         const std::map<std::string, int64_t>& controls,
                         std::vector<std::string>* refused) {
  for (const auto& [name, value] : controls)
    if (V4l2ControlIdOf(name) == 0)
      return InvalidArgument(device + ": control " + name +
                             ": unknown (known: " + V4l2ControlNameList() + ")");
  for (const auto& [name, value] : InApplyOrder(controls)) {
    Result<V4l2Control> now = SetV4l2Control(fd, device, name, value);
    if (now.ok()) continue;
    // The config does not fit this camera: an error, as a bad device path is.
    const StatusCode code = now.status().code();
    if (code == StatusCode::kNotFound || code == StatusCode::kOutOfRange) return now.status();
    refused->push_back(now.status().message());  // the driver's refusal: a warning
  }
  return OkStatus();
}

}  // namespace cvbar
