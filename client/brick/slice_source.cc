// The slice sources (slice_source.h): a loaded volume, a raw file and a raw
// NRRD read with pread, a DICOM series decoded file by file, and the
// procedural volume.
#include "client/brick/slice_source.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "client/volume/nrrd.h"

namespace cvbar {

namespace {

class VolumeSource final : public SliceSource {
 public:
  explicit VolumeSource(Volume v) : v_(std::move(v)) {
    meta_.dims = v_.dims;
    meta_.type = v_.voxels16.empty() ? BrickVoxelType::kU8 : BrickVoxelType::kU16;
    meta_.spacing_m = v_.spacing_m;
    meta_.ras_from_index = v_.ras_from_index;
    meta_.anatomical = v_.anatomical;
    meta_.window_low = v_.window_low;
    meta_.window_high = v_.window_high;
    meta_.name = v_.source;
  }
  const Meta& meta() const override { return meta_; }
  Status ReadSlice(int z, uint8_t* out) override {
    const size_t n = size_t(meta_.dims[0]) * size_t(meta_.dims[1]);
    if (meta_.type == BrickVoxelType::kU16) {
      std::memcpy(out, v_.voxels16.data() + n * size_t(z), n * 2);
    } else {
      std::memcpy(out, v_.voxels.data() + n * size_t(z), n);
    }
    return OkStatus();
  }

 private:
  Volume v_;
  Meta meta_;
};

class RawSource final : public SliceSource {
 public:
  RawSource(int fd, RawVolumeSpec spec, Meta meta)
      : fd_(fd), spec_(std::move(spec)), meta_(std::move(meta)) {}
  ~RawSource() override { close(fd_); }
  const Meta& meta() const override { return meta_; }
  Status ReadSlice(int z, uint8_t* out) override {
    const size_t bytes =
        size_t(meta_.dims[0]) * size_t(meta_.dims[1]) * size_t(BrickVoxelBytes(meta_.type));
    off_t at = off_t(spec_.header_bytes) + off_t(bytes) * z;
    size_t done = 0;
    while (done < bytes) {
      const ssize_t n = pread(fd_, out + done, bytes - done, at + off_t(done));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        return DataLoss(spec_.path + ": slice " + std::to_string(z) + ": " +
                        (n < 0 ? std::strerror(errno) : "unexpected end of file"));
      }
      done += size_t(n);
    }
    if (meta_.type == BrickVoxelType::kU16 && spec_.big_endian) {
      auto* p = reinterpret_cast<uint16_t*>(out);
      for (size_t i = 0; i < bytes / 2; ++i) p[i] = uint16_t((p[i] >> 8) | (p[i] << 8));
    }
    return OkStatus();
  }

 private:
  int fd_;
  RawVolumeSpec spec_;
  Meta meta_;
};

// Raw NRRD and DICOM: data values from a slice reader (NrrdSliceReader,
// DicomSliceReader: ReadSlice(z, float*)), windowed as NormaliseToU8's
// min/max window (ApplyWindow), found in a first pass over the slices.
template <class Reader>
class WindowedSource final : public SliceSource {
 public:
  WindowedSource(std::unique_ptr<Reader> reader, Meta meta)
      : reader_(std::move(reader)), meta_(std::move(meta)) {}
  const Meta& meta() const override { return meta_; }
  Status ReadSlice(int z, uint8_t* out) override {
    values_.resize(size_t(meta_.dims[0]) * size_t(meta_.dims[1]));
    CVBAR_RETURN_IF_ERROR(reader_->ReadSlice(z, values_.data()));
    const bool u16 = meta_.type == BrickVoxelType::kU16;
    ApplyWindow(values_.data(), values_.size(), meta_.window_low, meta_.window_high,
                u16 ? nullptr : out, u16 ? reinterpret_cast<uint16_t*>(out) : nullptr);
    return OkStatus();
  }
  // The data min/max over every slice (NormaliseToU8's kMinMax window).
  Status FindWindow() {
    values_.resize(size_t(meta_.dims[0]) * size_t(meta_.dims[1]));
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (int z = 0; z < meta_.dims[2]; ++z) {
      CVBAR_RETURN_IF_ERROR(reader_->ReadSlice(z, values_.data()));
      for (float x : values_) {
        if (!std::isfinite(x)) continue;
        lo = std::min<double>(lo, x);
        hi = std::max<double>(hi, x);
      }
    }
    if (!std::isfinite(lo)) lo = hi = 0;
    if (hi <= lo) hi = lo + 1;
    meta_.window_low = lo;
    meta_.window_high = hi;
    return OkStatus();
  }

  Reader& reader() { return *reader_; }
  Meta& mutable_meta() { return meta_; }

 private:
  std::unique_ptr<Reader> reader_;
  Meta meta_;
  std::vector<float> values_;
};

class ProceduralSource final : public SliceSource {
 public:
  explicit ProceduralSource(int size) : size_(size) {
    meta_.dims = {size, size, size};
    meta_.name = "procedural " + std::to_string(size);
  }
  const Meta& meta() const override { return meta_; }
  Status ReadSlice(int z, uint8_t* out) override {
    for (int y = 0; y < size_; ++y) {
      for (int x = 0; x < size_; ++x) *out++ = ProceduralVoxel(x, y, z, size_);
    }
    return OkStatus();
  }

 private:
  int size_;
  Meta meta_;
};

}  // namespace

std::unique_ptr<SliceSource> MakeVolumeSource(Volume volume) {
  return std::make_unique<VolumeSource>(std::move(volume));
}

Result<std::unique_ptr<SliceSource>> MakeRawSource(const RawVolumeSpec& spec) {
  CVBAR_RETURN_IF_ERROR(spec.Check());
  if (spec.type != VoxelType::kU8 && spec.type != VoxelType::kU16) {
    return InvalidArgument(spec.path + ": type: " + VoxelTypeName(spec.type) +
                           " is not streamed (u8, u16; other types through the volume loader)");
  }
  SliceSource::Meta meta;
  meta.dims = spec.dims;
  meta.type = spec.type == VoxelType::kU16 ? BrickVoxelType::kU16 : BrickVoxelType::kU8;
  meta.spacing_m = spec.spacing_m;
  meta.window_high = spec.type == VoxelType::kU16 ? 65535 : 255;
  meta.name = spec.path;
  const int fd = open(spec.path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return NotFound(spec.path + ": cannot open: " + std::strerror(errno));
  struct stat st {};
  const uint64_t need = uint64_t(spec.header_bytes) +
                        uint64_t(spec.dims[0]) * uint64_t(spec.dims[1]) * uint64_t(spec.dims[2]) *
                            uint64_t(BrickVoxelBytes(meta.type));
  if (fstat(fd, &st) != 0 || uint64_t(st.st_size) < need) {
    const uint64_t have = uint64_t(st.st_size);
    close(fd);
    return DataLoss(spec.path + ": truncated: the spec needs " + std::to_string(need) +
                    " bytes, the file has " + std::to_string(have));
  }
  return std::unique_ptr<SliceSource>(new RawSource(fd, spec, std::move(meta)));
}

Result<std::unique_ptr<SliceSource>> MakeNrrdSource(const std::string& path) {
  CVBAR_ASSIGN_OR_RETURN(NrrdHeader h, ReadNrrdHeader(path, 1 << 20));
  if (h.gzip) {
    CVBAR_ASSIGN_OR_RETURN(Volume v, LoadNrrd(path));
    return MakeVolumeSource(std::move(v));
  }
  SliceSource::Meta meta;
  meta.dims = h.dims;
  meta.type = h.type == NrrdType::kUint8 ? BrickVoxelType::kU8 : BrickVoxelType::kU16;
  meta.spacing_m = h.spacing_m;
  meta.ras_from_index = h.ras_from_index;
  meta.anatomical = h.anatomical;
  meta.name = path;
  CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<NrrdSliceReader> reader, NrrdSliceReader::Open(h));
  auto source =
      std::make_unique<WindowedSource<NrrdSliceReader>>(std::move(reader), std::move(meta));
  CVBAR_RETURN_IF_ERROR(source->FindWindow());
  return std::unique_ptr<SliceSource>(std::move(source));
}

Result<std::unique_ptr<SliceSource>> MakeDicomSource(const std::string& path,
                                                     const DicomLoadOptions& options) {
  CVBAR_ASSIGN_OR_RETURN(std::unique_ptr<DicomSliceReader> reader,
                         DicomSliceReader::Open(path, options));
  SliceSource::Meta meta;
  meta.dims = reader->dims();
  meta.type = BrickVoxelType::kU16;  // set below once every slice has been read
  meta.spacing_m = reader->spacing_m();
  meta.ras_from_index = reader->ras_from_index();
  meta.anatomical = true;
  meta.name = path;
  auto source =
      std::make_unique<WindowedSource<DicomSliceReader>>(std::move(reader), std::move(meta));
  CVBAR_RETURN_IF_ERROR(source->FindWindow());
  // As LoadDicom: unrescaled 8-bit data stays 8 bits, everything else 16.
  if (source->reader().source_type() == VoxelType::kU8) {
    source->mutable_meta().type = BrickVoxelType::kU8;
  }
  return std::unique_ptr<SliceSource>(std::move(source));
}

std::unique_ptr<SliceSource> MakeProceduralSource(int size) {
  return std::make_unique<ProceduralSource>(size);
}

uint8_t ProceduralVoxel(int x, int y, int z, int size) {
  // Coordinates in half voxels from the centre, so r2 is exact in integers.
  const int64_t dx = 2 * int64_t(x) + 1 - size, dy = 2 * int64_t(y) + 1 - size,
                dz = 2 * int64_t(z) + 1 - size;
  const int64_t r2 = dx * dx + dy * dy + dz * dz, big_r2 = int64_t(size) * size;
  if (r2 >= big_r2) return 0;
  if (r2 * 4 < big_r2) return 255;  // the core: r < size / 4 voxels
  uint32_t h = uint32_t(x) * 0x9E3779B1u ^ uint32_t(y) * 0x85EBCA77u ^ uint32_t(z) * 0xC2B2AE3Du;
  h ^= h >> 15;
  h *= 0x2C1B3C6Du;
  h ^= h >> 12;
  const int band = int(r2 * 12 / big_r2);
  return uint8_t((band % 2 ? 200 : 60) + (h & 31));
}

}  // namespace cvbar
