// V4l2Camera, one capture device through libv4l2: open, capability check,
// format negotiation, frame rate, the configured controls (v4l2_controls.h:
// a refused one is logged), the exposure read back, the ring of mmap
// buffers, and Read() (poll, DQBUF, convert, QBUF) with the driver's
// timestamps turned into mid-exposure times (MidExposureNs) (v4l2_source.h).
#include <libv4l2.h>
#include <poll.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "server/base/clock.h"
#include "server/base/log.h"
#include "server/sources/v4l2_controls.h"
#include "server/sources/v4l2_source.h"

namespace cvbar {

int64_t MidExposureNs(const timeval& timestamp, uint32_t flags, int64_t exposure_ns,
                      int64_t dequeue_ns) {
  const bool monotonic =
      (flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
  int64_t t = monotonic ? static_cast<int64_t>(timestamp.tv_sec) * 1000000000LL +
                              static_cast<int64_t>(timestamp.tv_usec) * 1000LL
                        : dequeue_ns;
  if (exposure_ns > 0) {
    const bool start_of_exposure =
        monotonic && (flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_SOE;
    t += start_of_exposure ? exposure_ns / 2 : -exposure_ns / 2;
  }
  return t;
}

Status V4l2Camera::Fail(StatusCode code, const std::string& step) {
  const std::string msg = device_ + ": " + step + ": " + std::strerror(errno);
  Close();
  return Status(code, msg);
}

Status V4l2Camera::Open(const Request& request) {
  Close();
  device_ = request.device;
  Result<int> opened = OpenV4l2Device(device_);  // errors name the device
  if (!opened.ok()) return opened.status();
  fd_ = *opened;
  v4l2_capability cap{};
  if (V4l2Ioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0)
    return Fail(StatusCode::kFailedPrecondition, "VIDIOC_QUERYCAP (not a V4L2 device?)");
  const uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING)) {
    Close();
    return FailedPrecondition(request.device + ": not a video capture device with streaming I/O");
  }

  // What the device offers, then the best match.
  std::vector<V4l2Format> offered;
  for (uint32_t i = 0;; ++i) {
    v4l2_fmtdesc fd{};
    fd.index = i;
    fd.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (V4l2Ioctl(fd_, VIDIOC_ENUM_FMT, &fd) < 0) break;
    for (uint32_t j = 0;; ++j) {
      v4l2_frmsizeenum fs{};
      fs.index = j;
      fs.pixel_format = fd.pixelformat;
      if (V4l2Ioctl(fd_, VIDIOC_ENUM_FRAMESIZES, &fs) < 0) break;
      if (fs.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
        offered.push_back({fd.pixelformat, static_cast<int>(fs.discrete.width),
                           static_cast<int>(fs.discrete.height)});
      } else {  // stepwise / continuous: the wanted size clamped into range
        const auto& s = fs.stepwise;
        const int w = std::clamp(request.format.width, static_cast<int>(s.min_width),
                                 static_cast<int>(s.max_width));
        const int h = std::clamp(request.format.height, static_cast<int>(s.min_height),
                                 static_cast<int>(s.max_height));
        offered.push_back({fd.pixelformat, w, h});
        break;
      }
    }
  }
  V4l2Format chosen = request.format;
  if (!offered.empty()) {
    Result<V4l2Format> c = ChooseFormat(offered, request.format);
    if (!c.ok()) {
      Close();
      return Status(c.status().code(), request.device + ": " + c.status().message());
    }
    chosen = *c;
  }

  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.width = static_cast<uint32_t>(chosen.width);
  fmt.fmt.pix.height = static_cast<uint32_t>(chosen.height);
  fmt.fmt.pix.pixelformat = chosen.fourcc;
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  if (V4l2Ioctl(fd_, VIDIOC_S_FMT, &fmt) < 0)
    return Fail(StatusCode::kFailedPrecondition, "VIDIOC_S_FMT");
  format_ = {fmt.fmt.pix.pixelformat, static_cast<int>(fmt.fmt.pix.width),
             static_cast<int>(fmt.fmt.pix.height)};
  bytes_per_line_ = static_cast<int>(fmt.fmt.pix.bytesperline);
  if (format_.fourcc != V4L2_PIX_FMT_YUYV && format_.fourcc != V4L2_PIX_FMT_MJPEG) {
    Close();
    return FailedPrecondition(request.device + ": driver chose " + FourccName(format_.fourcc) +
                              ", need YUYV or MJPEG");
  }

  // Frame rate (best effort: not every driver can set it).
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fps_ = request.fps;
  if (V4l2Ioctl(fd_, VIDIOC_G_PARM, &parm) == 0 &&
      (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME)) {
    parm.parm.capture.timeperframe.numerator = 1000;
    parm.parm.capture.timeperframe.denominator =
        static_cast<uint32_t>(std::lround(request.fps * 1000));
    if (V4l2Ioctl(fd_, VIDIOC_S_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0) {
      fps_ = static_cast<double>(parm.parm.capture.timeperframe.denominator) /
             parm.parm.capture.timeperframe.numerator;
    }
  }
  // The configured controls, before the exposure is read back.
  std::vector<std::string> refused;
  if (Status st = ApplyV4l2Controls(fd_, device_, request.controls, &refused); !st.ok()) {
    Close();
    return st;
  }
  for (const std::string& r : refused) CVBAR_LOG(kWarn, "sources", "%s", r.c_str());

  // Exposure is known only when it is not automatic (units of 100 us).
  exposure_ns_ = 0;
  v4l2_control ctrl{};
  ctrl.id = V4L2_CID_EXPOSURE_AUTO;
  if (V4l2Ioctl(fd_, VIDIOC_G_CTRL, &ctrl) == 0 &&
      (ctrl.value == V4L2_EXPOSURE_MANUAL || ctrl.value == V4L2_EXPOSURE_SHUTTER_PRIORITY)) {
    v4l2_control e{};
    e.id = V4L2_CID_EXPOSURE_ABSOLUTE;
    if (V4l2Ioctl(fd_, VIDIOC_G_CTRL, &e) == 0 && e.value > 0)
      exposure_ns_ = int64_t{e.value} * 100000;
  }

  v4l2_requestbuffers req{};
  req.count = static_cast<uint32_t>(request.buffers);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (V4l2Ioctl(fd_, VIDIOC_REQBUFS, &req) < 0)
    return Fail(StatusCode::kUnavailable, "VIDIOC_REQBUFS");
  if (req.count < 2) {
    Close();
    return ResourceExhausted(request.device + ": driver granted fewer than 2 buffers");
  }
  buffers_.resize(req.count);
  for (uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    buf.index = i;
    if (V4l2Ioctl(fd_, VIDIOC_QUERYBUF, &buf) < 0)
      return Fail(StatusCode::kUnavailable, "VIDIOC_QUERYBUF");
    void* p = v4l2_mmap(nullptr, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buf.m.offset);
    if (p == MAP_FAILED) return Fail(StatusCode::kUnavailable, "mmap");
    buffers_[i] = {p, buf.length};
    if (V4l2Ioctl(fd_, VIDIOC_QBUF, &buf) < 0) return Fail(StatusCode::kUnavailable, "VIDIOC_QBUF");
  }
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (V4l2Ioctl(fd_, VIDIOC_STREAMON, &type) < 0)
    return Fail(StatusCode::kUnavailable, "VIDIOC_STREAMON");
  streaming_ = true;
  have_sequence_ = false;
  return OkStatus();
}

std::string V4l2Camera::Describe() const {
  char buf[160];
  std::snprintf(buf, sizeof(buf), "%s %s %dx%d @ %g Hz", device_.c_str(),
                FourccName(format_.fourcc).c_str(), format_.width, format_.height, fps_);
  return buf;
}

Result<CameraFrame> V4l2Camera::Read(double timeout_s, uint64_t* skipped) {
  *skipped = 0;
  if (fd_ < 0) return FailedPrecondition(device_ + ": not open");
  pollfd pfd{fd_, POLLIN, 0};
  const int r = ::poll(&pfd, 1, static_cast<int>(timeout_s * 1000));
  if (r == 0 || (r < 0 && errno == EINTR))
    return Status(StatusCode::kDeadlineExceeded, device_ + ": no frame yet");
  if (r < 0) return Unavailable(device_ + ": poll: " + std::strerror(errno));
  if (pfd.revents & (POLLERR | POLLHUP | POLLNVAL)) {
    return Unavailable(device_ + ": device error (unplugged?)");
  }
  v4l2_buffer buf{};
  buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  buf.memory = V4L2_MEMORY_MMAP;
  if (V4l2Ioctl(fd_, VIDIOC_DQBUF, &buf) < 0) {
    if (errno == EAGAIN) return Status(StatusCode::kDeadlineExceeded, device_ + ": no frame yet");
    return Unavailable(device_ + ": VIDIOC_DQBUF: " + std::strerror(errno));
  }
  const int64_t dequeue_ns = MonotonicNowNs();
  if (have_sequence_ && buf.sequence > last_sequence_ + 1)
    *skipped = buf.sequence - last_sequence_ - 1;
  have_sequence_ = true;
  last_sequence_ = buf.sequence;

  CameraFrame frame;
  frame.seq = buf.sequence;
  frame.t_capture_ns = MidExposureNs(buf.timestamp, buf.flags, exposure_ns_, dequeue_ns);
  Status st;
  if (buf.index >= buffers_.size()) {
    st = DataLoss(device_ + ": driver returned buffer index " + std::to_string(buf.index));
  } else if (buf.flags & V4L2_BUF_FLAG_ERROR) {
    st = DataLoss(device_ + ": driver flagged the frame as corrupt");
  } else {
    const auto* data = static_cast<const uint8_t*>(buffers_[buf.index].start);
    const size_t used = std::min<size_t>(buf.bytesused, buffers_[buf.index].length);
    st = format_.fourcc == V4L2_PIX_FMT_YUYV
             ? YuyvToBgr(data, used, format_.width, format_.height, bytes_per_line_, &frame.image)
             : MjpegToBgr(data, used, format_.width, format_.height, &frame.image);
    if (!st.ok()) st = Status(st.code(), device_ + ": " + st.message());
  }
  if (buf.index < buffers_.size() && V4l2Ioctl(fd_, VIDIOC_QBUF, &buf) < 0) {
    return Unavailable(device_ + ": VIDIOC_QBUF: " + std::strerror(errno));
  }
  if (!st.ok()) return st;
  return frame;
}

void V4l2Camera::Close() {
  if (fd_ < 0) return;
  if (streaming_) {
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    V4l2Ioctl(fd_, VIDIOC_STREAMOFF, &type);
    streaming_ = false;
  }
  for (auto& b : buffers_)
    if (b.start != nullptr) v4l2_munmap(b.start, b.length);
  buffers_.clear();
  v4l2_close(fd_);
  fd_ = -1;
}

}  // namespace cvbar
