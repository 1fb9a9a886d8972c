// Live cameras through Video4Linux2 (libv4l2: v4l2_open / v4l2_ioctl /
// v4l2_mmap, so libv4l's per-camera quirk fixes apply).
//
// Per camera: VIDIOC_QUERYCAP (capture + streaming), VIDIOC_ENUM_FMT /
// ENUM_FRAMESIZES and ChooseFormat(), VIDIOC_S_FMT (YUYV or MJPEG at the
// requested size), VIDIOC_S_PARM (frame rate), the camera's configured
// controls (v4l2_controls.h), VIDIOC_REQBUFS with `buffers`
// mmap buffers, QBUF + STREAMON, then poll() + DQBUF in the camera's own
// thread. Frames become BGR (YUYV: cv::cvtColor COLOR_YUV2BGR_YUYV; MJPEG:
// cv::imdecode, with the standard Huffman tables inserted when the camera
// omits them, as most UVC cameras do). Capture times come from the driver
// (MidExposureNs) and frames of the cameras are paired by a
// FrameSynchronizer (frame_sync.h).
//
// Failures: opening fails with a one-line error naming the device
// ("/dev/video7: cannot open: No such file or directory"); Start() fails
// when any camera cannot be opened. Once running, a camera that stops
// (ENODEV/EIO, or no frame within frame_timeout_s) is marked disconnected in
// camera_status() with the reason, its slot in the sets is empty, and it is
// reopened every reconnect_interval_s while the other cameras keep running.
// Next() returns UNAVAILABLE when no camera delivered for frame_timeout_s.
//
// The pure helpers below (formats, conversion, timestamps) carry the logic
// that can be tested without a camera.
#pragma once

#include <linux/videodev2.h>

#include <atomic>
#include <condition_variable>
#include <map>
#include <mutex>
#include <thread>

#include "server/sources/frame_source.h"
#include "server/sources/frame_sync.h"
#include "server/sources/source_util.h"

namespace cvbar {

// "YUYV" -> V4L2_PIX_FMT_YUYV, "MJPEG"/"MJPG" -> V4L2_PIX_FMT_MJPEG; 0 if unknown.
uint32_t FourccFromName(const std::string& name);
// The four characters of a fourcc ("YUYV").
std::string FourccName(uint32_t fourcc);

struct V4l2Format {
  uint32_t fourcc = 0;
  int width = 0;
  int height = 0;
  bool operator==(const V4l2Format&) const = default;
};

// Picks from what a device offers: the wanted fourcc at the wanted size;
// else the wanted fourcc at the nearest size (by area, then aspect); else
// the other supported fourcc (YUYV <-> MJPEG) likewise. Fails
// (FAILED_PRECONDITION) listing the offer when neither YUYV nor MJPEG is there.
Result<V4l2Format> ChooseFormat(const std::vector<V4l2Format>& offered, const V4l2Format& wanted);

// YUYV (4:2:2, Y0 U Y1 V) to BGR. bytes_per_line >= 2 * width; fails
// (DATA_LOSS) when the buffer is too small for the frame.
Status YuyvToBgr(const uint8_t* data, size_t bytes, int width, int height, int bytes_per_line,
                 cv::Mat* bgr);
// A JPEG lacking a DHT segment gets the standard tables (ITU-T T.81 K.3)
// inserted before its first SOF; others are returned unchanged.
std::vector<uint8_t> WithDefaultHuffmanTables(const uint8_t* data, size_t bytes);
// MJPEG frame to BGR; DATA_LOSS when it does not decode or has the wrong size
// (width/height <= 0: any size).
Status MjpegToBgr(const uint8_t* data, size_t bytes, int width, int height, cv::Mat* bgr);

// Mid-exposure time on CLOCK_MONOTONIC from a dequeued buffer's timestamp and
// flags. A MONOTONIC timestamp is used as is, others (UNKNOWN/COPY) are
// replaced by dequeue_ns. Start-of-exposure stamps (TSTAMP_SRC_SOE) get
// +exposure/2, end-of-frame stamps (TSTAMP_SRC_EOF, the UVC default) get
// -exposure/2; exposure_ns <= 0 (unknown, e.g. auto exposure) leaves the
// stamp as it is.
int64_t MidExposureNs(const timeval& timestamp, uint32_t flags, int64_t exposure_ns,
                      int64_t dequeue_ns);

// One V4L2 capture device (not thread-safe; owned by one capture thread).
class V4l2Camera {
 public:
  struct Request {
    std::string device;
    V4l2Format format{0x56595559 /* YUYV */, 640, 480};
    double fps = 60.0;
    int buffers = 4;
    // Set after the format, automatic modes first (ApplyV4l2Controls): a
    // name the device lacks or a value outside its range fails Open(); a
    // value the driver refuses is logged as a warning.
    std::map<std::string, int64_t> controls;
  };
  V4l2Camera() = default;
  ~V4l2Camera() { Close(); }
  V4l2Camera(const V4l2Camera&) = delete;
  V4l2Camera& operator=(const V4l2Camera&) = delete;

  // Opens, negotiates, maps buffers and starts streaming. Errors name the
  // device and the step.
  Status Open(const Request& request);
  // Waits up to timeout_s for a frame. DEADLINE_EXCEEDED: none yet;
  // UNAVAILABLE: the device is gone (ENODEV/EIO), Close() and reopen;
  // DATA_LOSS: this frame was corrupt (the stream continues). `skipped`
  // receives the driver's sequence gap (frames it dropped).
  Result<CameraFrame> Read(double timeout_s, uint64_t* skipped);
  void Close();
  bool is_open() const { return fd_ >= 0; }
  const V4l2Format& format() const { return format_; }
  double fps() const { return fps_; }
  std::string Describe() const;  // "/dev/video0 YUYV 640x480 @ 60 Hz"

 private:
  struct Buffer {
    void* start = nullptr;
    size_t length = 0;
  };
  Status Fail(StatusCode code, const std::string& step);  // closes, builds the message

  std::string device_;
  int fd_ = -1;
  V4l2Format format_;
  int bytes_per_line_ = 0;
  double fps_ = 0.0;
  int64_t exposure_ns_ = 0;
  std::vector<Buffer> buffers_;
  bool streaming_ = false;
  bool have_sequence_ = false;
  uint32_t last_sequence_ = 0;
};

class V4l2Source : public FrameSource {
 public:
  struct Options {
    std::vector<std::string> devices;
    std::vector<std::string> names;
    // Per camera (may be shorter than devices): source.cameras[i].controls.
    std::vector<std::map<std::string, int64_t>> controls;
    V4l2SourceConfig v4l2;
    double fps = 60.0;
    Status Check() const;  // "source.cameras[0].device: missing"
  };
  explicit V4l2Source(Options options);  // aborts on bad options
  ~V4l2Source() override;

  std::string Describe() const override;
  bool live() const override { return true; }
  int camera_count() const override { return static_cast<int>(options_.devices.size()); }
  Status Start() override;
  Result<FrameSet> Next() override;
  std::vector<CameraStatus> camera_status() const override { return board_.Snapshot(); }
  void Stop() override;

 private:
  void CaptureLoop(int camera, std::unique_ptr<V4l2Camera> cam);

  Options options_;
  StatusBoard board_;
  StopSignal stop_;
  std::mutex mu_;  // guards sync_, last_frame_ns_
  std::condition_variable cv_;
  FrameSynchronizer sync_;
  std::vector<std::thread> threads_;
  std::vector<std::string> described_;
  int64_t last_frame_ns_ = 0;
  bool started_ = false;
};

}  // namespace cvbar
