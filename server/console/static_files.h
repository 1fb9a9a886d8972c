// StaticFiles: the console's pages, served read-only from one folder (module
// server/console, target cvbar_console; used by ConsoleServer, http_server.h).
//
// A request path (percent-decoded, as HttpRequest::path: "/cameras.html",
// "/vendor/three.module.js") names a file under the root; "/" and any path
// ending in '/' name that folder's index.html. What may leave the root is
// refused before the file system is asked anything:
//
//   400  a path not starting with '/' (absolute-form targets, "C:\x"), a NUL
//        or other control byte, a backslash, an empty segment ("//etc"), a
//        "." or ".." segment -- also when it came percent-encoded ("%2e%2e"),
//        since the path is checked after decoding -- or more than
//        kMaxStaticPathBytes bytes;
//   404  a segment starting with '.' (".git", ".env": never served), a file
//        that does not exist, a folder without its trailing '/', anything
//        that is not a regular file (FIFO, device, socket), and a path whose
//        real location (realpath(3), every symlink resolved) is not inside
//        the root's real location: a symlink inside the root may point
//        elsewhere inside it, never out of it (so the build must copy the
//        pages into the root, not link them from the source tree);
//   403  a regular file larger than the bound (kMaxStaticFileBytes, 8 MiB).
//
// The file is opened with O_NOFOLLOW | O_NONBLOCK (a FIFO planted in the
// root cannot block the io thread) and checked with fstat on that descriptor.
// The check-then-open window (realpath, then open) matters only to someone
// who can already write into the root, which is the daemon's own folder.
//
// The answer carries the open descriptor (the server streams it with
// Beast's file_body, a few KiB at a time, so serving costs no memory per
// file), its size and its MIME type, chosen by the requested name's
// extension: html, js, mjs, css, png, jpg/jpeg, svg, json, map, woff2, ico,
// txt, wasm; anything else is application/octet-stream. Responses are
// marked `Cache-Control: no-cache` by the server (pages change with the
// build; a browser revalidates).
//
//   StaticFiles files("/usr/share/cvbar/console");
//   StaticFile f = files.Open("/cameras.html");
//   if (f.status != 200) return JsonError(f.status, f.error);
//   ... stream f.fd() (f.size bytes, f.content_type) ...
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>

namespace cvbar {

constexpr uint64_t kMaxStaticFileBytes = uint64_t{8} << 20;
constexpr size_t kMaxStaticPathBytes = 1024;

// One answer of StaticFiles::Open: an open file (status 200) or a refusal.
// Move-only; closes the descriptor it still owns.
class StaticFile {
 public:
  StaticFile() = default;
  StaticFile(int status, std::string error) : status(status), error(std::move(error)) {}
  StaticFile(StaticFile&& other) noexcept;
  StaticFile& operator=(StaticFile&& other) noexcept;
  StaticFile(const StaticFile&) = delete;
  StaticFile& operator=(const StaticFile&) = delete;
  ~StaticFile();

  int fd() const { return fd_; }
  int release_fd();  // the caller owns it now; -1 left here

  int status = 404;          // 200, 400, 403 or 404
  std::string error;         // one line when status != 200 (never an OS path)
  std::string content_type;  // 200: "text/html; charset=utf-8", ...
  uint64_t size = 0;         // 200: bytes

 private:
  friend class StaticFiles;
  int fd_ = -1;
};

class StaticFiles {
 public:
  // `root`: the folder (need not exist yet; each Open resolves it). Empty:
  // nothing is served (404).
  explicit StaticFiles(std::string root = "", uint64_t max_file_bytes = kMaxStaticFileBytes);

  bool enabled() const { return !root_.empty(); }
  const std::string& root() const { return root_; }
  // The file for a decoded request path, or a refusal (above). Never throws;
  // blocks only on the local file system.
  StaticFile Open(std::string_view path) const;
  // The MIME type for a file name by its extension (case-insensitive).
  static const char* ContentType(std::string_view name);

 private:
  std::string root_;
  uint64_t max_file_bytes_;
};

}  // namespace cvbar
