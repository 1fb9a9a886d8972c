// frame_psnr_bench: the image quality of a run against the full-quality run
// of the same views -- two cvbar-render `--sink raw` files of the same
// --head-path orbit (its pose depends only on the frame index, so frame k
// of both shows the same view), PSNR of 8-bit RGB over every viewport of
// each frame. Prints, for scripts/bench (issue 19's figures):
//
//   quality: 72 frames (head still from frame 48): PSNR while moving mean 38.9 dB
//   (min 36.0); 10 frames after the stop 38.4 dB; >= 50 dB from frame -; at
//   the end 38.4 dB
//
//   build/bench/frame_psnr_bench FULL.raw TEST.raw [--hold-after N]
//
// The raw records are cvbar-render's (client/render/output_sink.h, RawSink):
// every size is checked against the file before anything is read or kept.
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace {

struct Record {
  uint64_t frame = 0;
  uint32_t viewport = 0, width = 0, height = 0;
  std::vector<uint8_t> rgba;
};

uint32_t U32(const uint8_t* p) { return p[0] | p[1] << 8 | p[2] << 16 | uint32_t(p[3]) << 24; }
uint64_t U64(const uint8_t* p) { return U32(p) | uint64_t(U32(p + 4)) << 32; }

// The next record of `f`: false at the end; exits with one line on a bad one.
bool ReadRecord(std::FILE* f, const char* path, Record* r) {
  uint8_t h[32];
  const size_t got = std::fread(h, 1, sizeof h, f);
  if (got == 0) return false;
  if (got != sizeof h || std::memcmp(h, "CVBF", 4) != 0 || U32(h + 4) != 32) {
    std::fprintf(stderr, "frame_psnr_bench: %s: not a cvbar-render raw record\n", path);
    std::exit(1);
  }
  r->frame = U64(h + 8);
  r->viewport = U32(h + 16);
  r->width = U32(h + 20);
  r->height = U32(h + 24);
  const uint32_t stride = U32(h + 28);
  if (r->width < 1 || r->width > 16384 || r->height < 1 || r->height > 16384 ||
      stride != 4 * r->width) {
    std::fprintf(stderr, "frame_psnr_bench: %s: frame %llu: bad size %ux%u stride %u\n", path,
                 (unsigned long long)r->frame, r->width, r->height, stride);
    std::exit(1);
  }
  r->rgba.resize(size_t(stride) * r->height);
  if (std::fread(r->rgba.data(), 1, r->rgba.size(), f) != r->rgba.size()) {
    std::fprintf(stderr, "frame_psnr_bench: %s: frame %llu: truncated\n", path,
                 (unsigned long long)r->frame);
    std::exit(1);
  }
  return true;
}

struct FrameError {
  double squared = 0;  // summed over the frame's viewports, RGB
  double samples = 0;
  double Psnr() const {
    if (samples == 0) return 0;
    const double mse = squared / samples;
    return mse == 0 ? std::numeric_limits<double>::infinity()
                    : 10 * std::log10(255.0 * 255.0 / mse);
  }
};

std::string Db(double psnr) {
  if (std::isinf(psnr)) return "inf dB";
  char text[32];
  std::snprintf(text, sizeof text, "%.1f dB", psnr);
  return text;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: frame_psnr_bench FULL.raw TEST.raw [--hold-after N]\n");
    return 2;
  }
  long hold_after = -1;
  for (int i = 3; i < argc; ++i) {
    if (std::strcmp(argv[i], "--hold-after") == 0 && i + 1 < argc) {
      char* end = nullptr;
      hold_after = std::strtol(argv[++i], &end, 10);
      if (*end != '\0' || hold_after < 0) {
        std::fprintf(stderr, "frame_psnr_bench: --hold-after: '%s' is not a frame\n", argv[i]);
        return 2;
      }
    } else {
      std::fprintf(stderr, "frame_psnr_bench: unknown argument '%s'\n", argv[i]);
      return 2;
    }
  }
  std::FILE* full = std::fopen(argv[1], "rb");
  std::FILE* test = std::fopen(argv[2], "rb");
  if (full == nullptr || test == nullptr) {
    std::fprintf(stderr, "frame_psnr_bench: %s: %s\n", full == nullptr ? argv[1] : argv[2],
                 std::strerror(errno));
    return 1;
  }
  std::vector<FrameError> frames;
  Record a, b;
  while (ReadRecord(full, argv[1], &a)) {
    if (!ReadRecord(test, argv[2], &b) || a.frame != b.frame || a.viewport != b.viewport ||
        a.width != b.width || a.height != b.height) {
      std::fprintf(stderr, "frame_psnr_bench: frame %llu viewport %u: the runs differ in shape\n",
                   (unsigned long long)a.frame, a.viewport);
      return 1;
    }
    if (a.frame >= frames.size()) frames.resize(a.frame + 1);
    FrameError& e = frames[a.frame];
    for (size_t i = 0; i < a.rgba.size(); i += 4) {
      for (int c = 0; c < 3; ++c) {
        const double d = double(a.rgba[i + c]) - double(b.rgba[i + c]);
        e.squared += d * d;
      }
      e.samples += 3;
    }
  }
  std::fclose(full);
  std::fclose(test);
  if (frames.empty()) {
    std::fprintf(stderr, "frame_psnr_bench: %s: no frames\n", argv[1]);
    return 1;
  }
  const size_t n = frames.size();
  const size_t moving_end = hold_after >= 0 ? std::min(n, size_t(hold_after)) : n;
  double sum = 0, low = std::numeric_limits<double>::infinity();
  size_t counted = 0;
  for (size_t k = 0; k < moving_end; ++k) {
    const double p = frames[k].Psnr();
    low = std::min(low, p);
    if (!std::isinf(p)) {
      sum += p;
      ++counted;
    }
  }
  std::string after = "-", from = "-";
  if (hold_after >= 0 && size_t(hold_after) + 10 < n) after = Db(frames[hold_after + 10].Psnr());
  if (hold_after >= 0) {
    for (size_t k = size_t(hold_after); k < n; ++k) {
      if (frames[k].Psnr() >= 50) {
        from = std::to_string(k) + " (" + std::to_string(k - hold_after) + " after the stop)";
        break;
      }
    }
  }
  std::printf("quality: %zu frames", n);
  if (hold_after >= 0) std::printf(" (head still from frame %ld)", hold_after);
  std::printf(": PSNR %s mean %s (min %s)", hold_after >= 0 ? "while moving" : "over the run",
              counted > 0 ? Db(sum / double(counted)).c_str() : "inf dB", Db(low).c_str());
  if (hold_after >= 0)
    std::printf("; 10 frames after the stop %s; >= 50 dB from frame %s", after.c_str(),
                from.c_str());
  std::printf("; at the end %s\n", Db(frames.back().Psnr()).c_str());
  return 0;
}
