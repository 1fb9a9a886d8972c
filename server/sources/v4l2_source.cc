#include "server/sources/v4l2_source.h"

#include <fcntl.h>
#include <libv4l2.h>
#include <poll.h>
#include <sys/mman.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {

uint32_t FourccFromName(const std::string& name) {
  if (name == "YUYV" || name == "YUY2") return V4L2_PIX_FMT_YUYV;
  if (name == "MJPEG" || name == "MJPG") return V4L2_PIX_FMT_MJPEG;
  return 0;
}

std::string FourccName(uint32_t f) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((f >> (8 * i)) & 0xff);
    s[static_cast<size_t>(i)] = (c >= 32 && c < 127) ? c : '?';
  }
  return s;
}

Result<V4l2Format> ChooseFormat(const std::vector<V4l2Format>& offered, const V4l2Format& wanted) {
  auto best_of = [&](uint32_t fourcc) -> std::optional<V4l2Format> {
    std::optional<V4l2Format> best;
    double best_cost = 1e300;
    const double want_area = static_cast<double>(wanted.width) * wanted.height;
    const double want_aspect = static_cast<double>(wanted.width) / std::max(1, wanted.height);
    for (const auto& f : offered) {
      if (f.fourcc != fourcc || f.width <= 0 || f.height <= 0) continue;
      const double area = static_cast<double>(f.width) * f.height;
      const double aspect = static_cast<double>(f.width) / f.height;
      // Size first (log area ratio), then aspect; exact is zero.
      const double cost =
          std::abs(std::log(area / want_area)) * 10 + std::abs(aspect - want_aspect);
      if (cost < best_cost) best_cost = cost, best = f;
    }
    return best;
  };
  const uint32_t other =
      wanted.fourcc == V4L2_PIX_FMT_MJPEG ? V4L2_PIX_FMT_YUYV : V4L2_PIX_FMT_MJPEG;
  if (auto f = best_of(wanted.fourcc)) return *f;
  if (auto f = best_of(other)) return *f;
  std::string list;
  for (const auto& f : offered) {
    list += (list.empty() ? "" : ", ") + FourccName(f.fourcc) + " " + std::to_string(f.width) +
            "x" + std::to_string(f.height);
  }
  return FailedPrecondition("offers neither YUYV nor MJPEG (offers: " +
                            (list.empty() ? std::string("nothing") : list) + ")");
}

Status YuyvToBgr(const uint8_t* data, size_t bytes, int width, int height, int bytes_per_line,
                 cv::Mat* bgr) {
  if (width <= 0 || height <= 0 || (width & 1) != 0)
    return InvalidArgument("YUYV: width must be even and positive, height positive");
  if (bytes_per_line < 2 * width) bytes_per_line = 2 * width;
  const size_t need = static_cast<size_t>(bytes_per_line) * (height - 1) + 2 * width;
  if (bytes < need) {
    return DataLoss("YUYV frame of " + std::to_string(bytes) + " bytes, " + std::to_string(width) +
                    "x" + std::to_string(height) + " needs " + std::to_string(need));
  }
  const cv::Mat yuyv(height, width, CV_8UC2, const_cast<uint8_t*>(data),
                     static_cast<size_t>(bytes_per_line));
  cv::cvtColor(yuyv, *bgr, cv::COLOR_YUV2BGR_YUYV);
  return OkStatus();
}

namespace {

// Standard Huffman tables (ITU-T T.81 Annex K.3): DC and AC, luminance and
// chrominance, as (bits[16], values).
const uint8_t kDcLumBits[16] = {0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0};
const uint8_t kDcChrBits[16] = {0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0};
const uint8_t kDcVals[12] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
const uint8_t kAcLumBits[16] = {0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7d};
const uint8_t kAcLumVals[162] = {
    0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61,
    0x07, 0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xa1, 0x08, 0x23, 0x42, 0xb1, 0xc1, 0x15, 0x52,
    0xd1, 0xf0, 0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0a, 0x16, 0x17, 0x18, 0x19, 0x1a, 0x25,
    0x26, 0x27, 0x28, 0x29, 0x2a, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44, 0x45,
    0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63, 0x64,
    0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a, 0x83,
    0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99,
    0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4, 0xb5, 0xb6,
    0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca, 0xd2, 0xd3,
    0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe1, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7, 0xe8,
    0xe9, 0xea, 0xf1, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa};
const uint8_t kAcChrBits[16] = {0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77};
const uint8_t kAcChrVals[162] = {
    0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61,
    0x71, 0x13, 0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xa1, 0xb1, 0xc1, 0x09, 0x23, 0x33,
    0x52, 0xf0, 0x15, 0x62, 0x72, 0xd1, 0x0a, 0x16, 0x24, 0x34, 0xe1, 0x25, 0xf1, 0x17, 0x18,
    0x19, 0x1a, 0x26, 0x27, 0x28, 0x29, 0x2a, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3a, 0x43, 0x44,
    0x45, 0x46, 0x47, 0x48, 0x49, 0x4a, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x63,
    0x64, 0x65, 0x66, 0x67, 0x68, 0x69, 0x6a, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7a,
    0x82, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89, 0x8a, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97,
    0x98, 0x99, 0x9a, 0xa2, 0xa3, 0xa4, 0xa5, 0xa6, 0xa7, 0xa8, 0xa9, 0xaa, 0xb2, 0xb3, 0xb4,
    0xb5, 0xb6, 0xb7, 0xb8, 0xb9, 0xba, 0xc2, 0xc3, 0xc4, 0xc5, 0xc6, 0xc7, 0xc8, 0xc9, 0xca,
    0xd2, 0xd3, 0xd4, 0xd5, 0xd6, 0xd7, 0xd8, 0xd9, 0xda, 0xe2, 0xe3, 0xe4, 0xe5, 0xe6, 0xe7,
    0xe8, 0xe9, 0xea, 0xf2, 0xf3, 0xf4, 0xf5, 0xf6, 0xf7, 0xf8, 0xf9, 0xfa};

std::vector<uint8_t> DefaultDht() {
  std::vector<uint8_t> seg = {0xff, 0xc4, 0, 0};
  auto table = [&seg](uint8_t class_id, const uint8_t* bits, const uint8_t* vals, size_t n) {
    seg.push_back(class_id);
    seg.insert(seg.end(), bits, bits + 16);
    seg.insert(seg.end(), vals, vals + n);
  };
  table(0x00, kDcLumBits, kDcVals, 12);
  table(0x10, kAcLumBits, kAcLumVals, 162);
  table(0x01, kDcChrBits, kDcVals, 12);
  table(0x11, kAcChrBits, kAcChrVals, 162);
  const size_t len = seg.size() - 2;
  seg[2] = static_cast<uint8_t>(len >> 8);
  seg[3] = static_cast<uint8_t>(len & 0xff);
  return seg;
}

}  // namespace

std::vector<uint8_t> WithDefaultHuffmanTables(const uint8_t* data, size_t bytes) {
  std::vector<uint8_t> out(data, data + bytes);
  if (bytes < 4 || data[0] != 0xff || data[1] != 0xd8) return out;
  size_t i = 2;
  while (i + 4 <= bytes) {
    if (data[i] != 0xff) return out;  // not a marker: leave it to the decoder
    const uint8_t marker = data[i + 1];
    if (marker == 0xff) {  // fill byte
      ++i;
      continue;
    }
    if (marker == 0xc4) return out;  // has its own tables
    if (marker == 0xda) {            // start of scan without tables: insert them
      const std::vector<uint8_t> dht = DefaultDht();
      out.insert(out.begin() + static_cast<std::ptrdiff_t>(i), dht.begin(), dht.end());
      return out;
    }
    const size_t len = (static_cast<size_t>(data[i + 2]) << 8) | data[i + 3];
    i += 2 + len;
  }
  return out;
}

Status MjpegToBgr(const uint8_t* data, size_t bytes, int width, int height, cv::Mat* bgr) {
  const std::vector<uint8_t> jpeg = WithDefaultHuffmanTables(data, bytes);
  cv::Mat decoded;
  try {
    decoded = cv::imdecode(
        cv::Mat(1, static_cast<int>(jpeg.size()), CV_8U, const_cast<uint8_t*>(jpeg.data())),
        cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return DataLoss(std::string("MJPEG frame does not decode: ") + e.what());
  }
  if (decoded.empty())
    return DataLoss("MJPEG frame of " + std::to_string(bytes) + " bytes does not decode");
  if (width > 0 && height > 0 && (decoded.cols != width || decoded.rows != height)) {
    return DataLoss("MJPEG frame is " + std::to_string(decoded.cols) + "x" +
                    std::to_string(decoded.rows) + ", expected " + std::to_string(width) + "x" +
                    std::to_string(height));
  }
  *bgr = decoded;
  return OkStatus();
}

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

// ---------------------------------------------------------------------------

namespace {

int Xioctl(int fd, unsigned long request, void* arg) {  // NOLINT(runtime/int): ioctl's type
  int r;
  do {
    r = v4l2_ioctl(fd, request, arg);
  } while (r == -1 && errno == EINTR);
  return r;
}

}  // namespace

Status V4l2Camera::Fail(StatusCode code, const std::string& step) {
  const std::string msg = device_ + ": " + step + ": " + std::strerror(errno);
  Close();
  return Status(code, msg);
}

Status V4l2Camera::Open(const Request& request) {
  Close();
  device_ = request.device;
  fd_ = v4l2_open(device_.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) {
    const int err = errno;
    if (err == ENOTTY) {  // libv4l2 refuses what answers no VIDIOC_QUERYCAP
      return FailedPrecondition(device_ + ": not a V4L2 device: " + std::strerror(err));
    }
    const StatusCode code = err == ENOENT   ? StatusCode::kNotFound
                            : err == EACCES ? StatusCode::kPermissionDenied
                                            : StatusCode::kUnavailable;
    return Status(code, device_ + ": cannot open: " + std::strerror(err));
  }
  v4l2_capability cap{};
  if (Xioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0)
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
    if (Xioctl(fd_, VIDIOC_ENUM_FMT, &fd) < 0) break;
    for (uint32_t j = 0;; ++j) {
      v4l2_frmsizeenum fs{};
      fs.index = j;
      fs.pixel_format = fd.pixelformat;
      if (Xioctl(fd_, VIDIOC_ENUM_FRAMESIZES, &fs) < 0) break;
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
  if (Xioctl(fd_, VIDIOC_S_FMT, &fmt) < 0)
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
  if (Xioctl(fd_, VIDIOC_G_PARM, &parm) == 0 &&
      (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME)) {
    parm.parm.capture.timeperframe.numerator = 1000;
    parm.parm.capture.timeperframe.denominator =
        static_cast<uint32_t>(std::lround(request.fps * 1000));
    if (Xioctl(fd_, VIDIOC_S_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0) {
      fps_ = static_cast<double>(parm.parm.capture.timeperframe.denominator) /
             parm.parm.capture.timeperframe.numerator;
    }
  }
  // Exposure is known only when it is not automatic (units of 100 us).
  exposure_ns_ = 0;
  v4l2_control ctrl{};
  ctrl.id = V4L2_CID_EXPOSURE_AUTO;
  if (Xioctl(fd_, VIDIOC_G_CTRL, &ctrl) == 0 &&
      (ctrl.value == V4L2_EXPOSURE_MANUAL || ctrl.value == V4L2_EXPOSURE_SHUTTER_PRIORITY)) {
    v4l2_control e{};
    e.id = V4L2_CID_EXPOSURE_ABSOLUTE;
    if (Xioctl(fd_, VIDIOC_G_CTRL, &e) == 0 && e.value > 0)
      exposure_ns_ = int64_t{e.value} * 100000;
  }

  v4l2_requestbuffers req{};
  req.count = static_cast<uint32_t>(request.buffers);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (Xioctl(fd_, VIDIOC_REQBUFS, &req) < 0)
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
    if (Xioctl(fd_, VIDIOC_QUERYBUF, &buf) < 0)
      return Fail(StatusCode::kUnavailable, "VIDIOC_QUERYBUF");
    void* p = v4l2_mmap(nullptr, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buf.m.offset);
    if (p == MAP_FAILED) return Fail(StatusCode::kUnavailable, "mmap");
    buffers_[i] = {p, buf.length};
    if (Xioctl(fd_, VIDIOC_QBUF, &buf) < 0) return Fail(StatusCode::kUnavailable, "VIDIOC_QBUF");
  }
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (Xioctl(fd_, VIDIOC_STREAMON, &type) < 0)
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
  if (Xioctl(fd_, VIDIOC_DQBUF, &buf) < 0) {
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
  if (buf.index < buffers_.size() && Xioctl(fd_, VIDIOC_QBUF, &buf) < 0) {
    return Unavailable(device_ + ": VIDIOC_QBUF: " + std::strerror(errno));
  }
  if (!st.ok()) return st;
  return frame;
}

void V4l2Camera::Close() {
  if (fd_ < 0) return;
  if (streaming_) {
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    Xioctl(fd_, VIDIOC_STREAMOFF, &type);
    streaming_ = false;
  }
  for (auto& b : buffers_)
    if (b.start != nullptr) v4l2_munmap(b.start, b.length);
  buffers_.clear();
  v4l2_close(fd_);
  fd_ = -1;
}

// ---------------------------------------------------------------------------

Status V4l2Source::Options::Check() const {
  if (devices.empty()) return InvalidArgument("source.cameras: need at least one camera");
  for (size_t i = 0; i < devices.size(); ++i) {
    if (devices[i].empty())
      return InvalidArgument("source.cameras[" + std::to_string(i) + "].device: missing");
  }
  // UVC cameras stream at most some hundreds of frames a second.
  if (!(fps > 0 && fps <= 1000))
    return InvalidArgument("source.fps: must be in (0, 1000] Hz for v4l2");
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("source.v4l2", v4l2));  // frame_source.cc
  if (v4l2.width & 1) return InvalidArgument("source.v4l2.width: must be even (YUYV pairs pixels)");
  if (FourccFromName(v4l2.pixel_format) == 0)
    return InvalidArgument("source.v4l2.pixel_format: must be YUYV or MJPEG (got \"" +
                           v4l2.pixel_format + "\")");
  return OkStatus();
}

namespace {

FrameSyncOptions SyncOptionsFor(const V4l2Source::Options& o) {
  FrameSyncOptions s;
  s.camera_count = static_cast<int>(o.devices.size());
  const double period_ms = 1000.0 / o.fps;
  s.tolerance_ns = SecondsToNs(
      1e-3 * (o.v4l2.pair_tolerance_ms > 0 ? o.v4l2.pair_tolerance_ms : 0.5 * period_ms));
  s.max_wait_ns = SecondsToNs(1e-3 * (o.v4l2.max_wait_ms > 0 ? o.v4l2.max_wait_ms : 3 * period_ms));
  s.max_queue = static_cast<size_t>(std::max(4, o.v4l2.buffers * 2));
  return s;
}

}  // namespace

V4l2Source::V4l2Source(Options options)
    : options_([&] {
        CVBAR_CHECK(options.Check().ok());
        return std::move(options);
      }()),
      board_([&] {
        std::vector<SourceCameraConfig> cams(options_.devices.size());
        for (size_t i = 0; i < cams.size(); ++i)
          cams[i].name = i < options_.names.size() && !options_.names[i].empty()
                             ? options_.names[i]
                             : options_.devices[i];
        return CameraNames(cams, static_cast<int>(cams.size()));
      }()),
      sync_(SyncOptionsFor(options_)) {}

V4l2Source::~V4l2Source() { Stop(); }

std::string V4l2Source::Describe() const {
  std::string s = "v4l2(";
  for (size_t i = 0; i < options_.devices.size(); ++i) {
    s += (i ? ", " : "") + (i < described_.size() ? described_[i] : options_.devices[i]);
  }
  return s + ")";
}

Status V4l2Source::Start() {
  if (started_) return FailedPrecondition("v4l2: already started");
  // Open every camera here so that configuration errors come back to the caller.
  std::vector<std::unique_ptr<V4l2Camera>> cams;
  for (size_t i = 0; i < options_.devices.size(); ++i) {
    auto cam = std::make_unique<V4l2Camera>();
    V4l2Camera::Request req;
    req.device = options_.devices[i];
    req.format = {FourccFromName(options_.v4l2.pixel_format), options_.v4l2.width,
                  options_.v4l2.height};
    req.fps = options_.fps;
    req.buffers = options_.v4l2.buffers;
    CVBAR_RETURN_IF_ERROR(cam->Open(req));
    described_.push_back(cam->Describe());
    CVBAR_LOG(kInfo, "sources", "opened %s", described_.back().c_str());
    board_.SetConnected(static_cast<int>(i), true);
    cams.push_back(std::move(cam));
  }
  started_ = true;
  last_frame_ns_ = MonotonicNowNs();
  for (size_t i = 0; i < cams.size(); ++i) {
    threads_.emplace_back(&V4l2Source::CaptureLoop, this, static_cast<int>(i), std::move(cams[i]));
  }
  return OkStatus();
}

void V4l2Source::CaptureLoop(int camera, std::unique_ptr<V4l2Camera> cam) {
  const size_t c = static_cast<size_t>(camera);
  V4l2Camera::Request req;
  req.device = options_.devices[c];
  req.format = {FourccFromName(options_.v4l2.pixel_format), options_.v4l2.width,
                options_.v4l2.height};
  req.fps = options_.fps;
  req.buffers = options_.v4l2.buffers;
  int64_t last_ok = MonotonicNowNs();
  auto disconnect = [&](const std::string& why) {
    cam->Close();
    board_.SetConnected(camera, false);
    board_.SetError(camera, why);
    CVBAR_LOG(kWarn, "sources", "%s; reconnecting every %.1f s", why.c_str(),
              options_.v4l2.reconnect_interval_s);
    std::lock_guard<std::mutex> lock(mu_);
    sync_.SetConnected(camera, false);
  };
  while (!stop_.stopped()) {
    if (!cam->is_open()) {
      if (!stop_.SleepFor(options_.v4l2.reconnect_interval_s)) break;
      const Status st = cam->Open(req);
      if (!st.ok()) {
        board_.SetError(camera, st.message());
        continue;
      }
      CVBAR_LOG(kInfo, "sources", "reconnected %s", cam->Describe().c_str());
      board_.SetConnected(camera, true);
      {
        std::lock_guard<std::mutex> lock(mu_);
        sync_.SetConnected(camera, true);
      }
      last_ok = MonotonicNowNs();
    }
    uint64_t skipped = 0;
    Result<CameraFrame> r = cam->Read(0.1, &skipped);
    if (skipped > 0) board_.Dropped(camera, skipped);
    const int64_t now = MonotonicNowNs();
    if (r.ok()) {
      last_ok = now;
      std::lock_guard<std::mutex> lock(mu_);
      sync_.Push(camera, std::move(r).value());
      last_frame_ns_ = now;
      cv_.notify_all();
      continue;
    }
    switch (r.status().code()) {
      case StatusCode::kDeadlineExceeded:
        if (NsToSeconds(now - last_ok) > options_.v4l2.frame_timeout_s) {
          char why[200];
          std::snprintf(why, sizeof(why), "%s: no frame for %.1f s", req.device.c_str(),
                        options_.v4l2.frame_timeout_s);
          disconnect(why);
        }
        break;
      case StatusCode::kDataLoss:
        board_.Dropped(camera);
        board_.SetError(camera, r.status().message());
        break;
      default:
        disconnect(r.status().message());
        break;
    }
  }
  cam->Close();
  board_.SetConnected(camera, false);
}

Result<FrameSet> V4l2Source::Next() {
  if (!started_) return FailedPrecondition("v4l2: Next() before Start()");
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    if (stop_.stopped()) return Status(StatusCode::kCancelled, "v4l2: stopped");
    const int64_t now = MonotonicNowNs();
    std::vector<uint64_t> dropped_before(options_.devices.size());
    for (size_t c = 0; c < dropped_before.size(); ++c)
      dropped_before[c] = sync_.dropped(static_cast<int>(c));
    std::optional<FrameSet> set = sync_.Pop(now);
    for (size_t c = 0; c < dropped_before.size(); ++c) {
      const uint64_t d = sync_.dropped(static_cast<int>(c)) - dropped_before[c];
      if (d > 0) board_.Dropped(static_cast<int>(c), d);
    }
    if (set) {
      for (size_t c = 0; c < set->frames.size(); ++c) {
        if (set->frames[c].ok()) {
          board_.Delivered(static_cast<int>(c), now);
        } else {
          board_.Dropped(static_cast<int>(c));
        }
      }
      return std::move(*set);
    }
    if (NsToSeconds(now - last_frame_ns_) > options_.v4l2.frame_timeout_s) {
      last_frame_ns_ = now;
      char msg[120];
      std::snprintf(msg, sizeof(msg), "v4l2: no camera delivered a frame for %.1f s",
                    options_.v4l2.frame_timeout_s);
      return Unavailable(msg);
    }
    cv_.wait_for(lock, std::chrono::milliseconds(5));
  }
}

void V4l2Source::Stop() {
  stop_.Stop();
  cv_.notify_all();
  for (auto& t : threads_)
    if (t.joinable()) t.join();
  threads_.clear();
}

}  // namespace cvbar
