#include "server/base/file_util.h"

#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <random>

namespace cvbar {
namespace {

// Maps an errno from open/write/rename onto a status code; the message is
// "<path>: <what>: <strerror>".
Status ErrnoStatus(int err, const std::string& path, const std::string& what) {
  std::string msg = path + ": " + what + ": " + std::strerror(err);
  switch (err) {
    case ENOENT:
    case ENOTDIR:
      return NotFound(std::move(msg));
    case EACCES:
    case EPERM:
    case EROFS:
      return Status(StatusCode::kPermissionDenied, std::move(msg));
    case EIO:
    case ENOSPC:
    case EDQUOT:
      return DataLoss(std::move(msg));
    default:
      return Unavailable(std::move(msg));
  }
}

// 16 hex digits from the kernel's random pool (std::random_device if that is
// unavailable): unguessable, so nobody can plant a file at the temporary name.
std::string RandomSuffix() {
  uint64_t r = 0;
  if (getrandom(&r, sizeof r, GRND_NONBLOCK) != static_cast<ssize_t>(sizeof r)) {
    std::random_device rd;
    r = (static_cast<uint64_t>(rd()) << 32) ^ rd();
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(r));
  return buf;
}

std::string FolderOf(const std::string& path) {
  const size_t slash = path.rfind('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

// Writes all of <bytes> to <fd>, retrying short writes and EINTR.
bool WriteAll(int fd, std::string_view bytes) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    done += static_cast<size_t>(n);
  }
  return true;
}

}  // namespace

Status WriteFileAtomic(const std::string& path, std::string_view bytes) {
  return WriteFileAtomic(path, bytes, nullptr);
}

Status WriteFileAtomic(const std::string& path, std::string_view bytes,
                       const std::function<Status(const std::string& written_path)>& validate) {
  const std::string folder = FolderOf(path);

  // The old file's permission bits, if there is an old file (through a
  // symlink at <path>: the rename replaces the link, the mode is the target's).
  struct stat old_st;
  const bool had_old = ::stat(path.c_str(), &old_st) == 0 && S_ISREG(old_st.st_mode);

  std::string tmp;
  int fd = -1;
  for (int attempt = 0; attempt < 64 && fd < 0; ++attempt) {
    tmp = path + ".tmp." + RandomSuffix();
    fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0666);
    if (fd < 0 && errno != EEXIST) {
      return ErrnoStatus(errno, path, "cannot create a temporary in " + folder);
    }
  }
  if (fd < 0) return Unavailable(path + ": no free temporary name in " + folder);

  // From here on every failure removes the temporary.
  auto fail = [&](Status s) {
    if (fd >= 0) ::close(fd);
    ::unlink(tmp.c_str());
    return s;
  };
  if (had_old && ::fchmod(fd, old_st.st_mode & 07777) != 0) {
    return fail(ErrnoStatus(errno, path, "cannot keep the file's mode"));
  }
  if (!WriteAll(fd, bytes)) return fail(ErrnoStatus(errno, path, "write failed"));
  if (::fsync(fd) != 0) return fail(ErrnoStatus(errno, path, "fsync failed"));
  const int closed = ::close(fd);
  fd = -1;
  if (closed != 0) return fail(ErrnoStatus(errno, path, "close failed"));

  if (validate) {
    Status v = validate(tmp);
    if (!v.ok()) return fail(Status(v.code(), path + ": not replaced: " + v.message()));
  }

  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    return fail(ErrnoStatus(errno, path, "rename failed"));
  }

  return SyncFolderAfterRename(path);
}

Status SyncFolderAfterRename(const std::string& path) {
  // The rename lives in the folder: without this fsync a power cut can bring
  // back the old file (or none) even though the data itself was synced.
  const std::string folder = FolderOf(path);
  const int dir_fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd < 0) return ErrnoStatus(errno, path, "replaced, but cannot open " + folder);
  const int synced = ::fsync(dir_fd);
  const int err = errno;
  ::close(dir_fd);
  // Some file systems cannot fsync a folder (EINVAL): nothing more to do there.
  if (synced != 0 && err != EINVAL) {
    return ErrnoStatus(err, path, "replaced, but fsync of " + folder + " failed");
  }
  return OkStatus();
}

Result<std::string> ReadFile(const std::string& path, size_t max_bytes) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return NotFound(path + ": cannot open: " + std::strerror(errno));
  Result<std::string> out = ReadFd(fd, max_bytes, path);
  ::close(fd);
  return out;
}

Result<std::string> ReadFd(int fd, size_t max_bytes, const std::string& name) {
  // Grows with what was actually read (never from st_size), up to one chunk
  // past the limit at most.
  std::string out;
  char chunk[64 * 1024];
  while (true) {
    const ssize_t n = ::read(fd, chunk, sizeof chunk);
    if (n < 0) {
      if (errno == EINTR) continue;
      return DataLoss(name + ": read failed: " + std::strerror(errno));
    }
    if (n == 0) return out;
    if (static_cast<size_t>(n) > max_bytes - out.size())
      return Status(StatusCode::kResourceExhausted,
                    name + ": larger than " + std::to_string(max_bytes) + " bytes");
    out.append(chunk, static_cast<size_t>(n));
  }
}

}  // namespace cvbar
