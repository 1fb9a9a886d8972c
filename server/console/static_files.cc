// StaticFiles (static_files.h): request paths checked segment by segment,
// resolved with realpath(3) against the root's real location, opened with
// O_NOFOLLOW | O_NONBLOCK and checked with fstat; MIME types by extension.
#include "server/console/static_files.h"

#include <fcntl.h>
#include <limits.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace cvbar {
namespace {

// realpath(3) of `path`, or empty when it cannot be resolved.
std::string RealPath(const std::string& path) {
  std::unique_ptr<char, decltype(&free)> resolved(realpath(path.c_str(), nullptr), &free);
  return resolved ? std::string(resolved.get()) : std::string();
}

bool Inside(const std::string& path, const std::string& root) {
  if (root == "/") return !path.empty() && path[0] == '/';
  return path.size() > root.size() && path.compare(0, root.size(), root) == 0 &&
         path[root.size()] == '/';
}

}  // namespace

StaticFile::StaticFile(StaticFile&& other) noexcept
    : status(other.status),
      error(std::move(other.error)),
      content_type(std::move(other.content_type)),
      size(other.size),
      fd_(std::exchange(other.fd_, -1)) {}

StaticFile& StaticFile::operator=(StaticFile&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    status = other.status;
    error = std::move(other.error);
    content_type = std::move(other.content_type);
    size = other.size;
    fd_ = std::exchange(other.fd_, -1);
  }
  return *this;
}

StaticFile::~StaticFile() {
  if (fd_ >= 0) ::close(fd_);
}

int StaticFile::release_fd() { return std::exchange(fd_, -1); }

StaticFiles::StaticFiles(std::string root, uint64_t max_file_bytes)
    : root_(std::move(root)), max_file_bytes_(max_file_bytes) {}

const char* StaticFiles::ContentType(std::string_view name) {
  const size_t slash = name.rfind('/');
  if (slash != std::string_view::npos) name.remove_prefix(slash + 1);
  const size_t dot = name.rfind('.');
  if (dot == std::string_view::npos) return "application/octet-stream";
  std::string ext(name.substr(dot + 1));
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  struct Type {
    const char* ext;
    const char* mime;
  };
  static constexpr Type kTypes[] = {
      {"html", "text/html; charset=utf-8"},
      {"htm", "text/html; charset=utf-8"},
      {"js", "text/javascript; charset=utf-8"},
      {"mjs", "text/javascript; charset=utf-8"},
      {"css", "text/css; charset=utf-8"},
      {"png", "image/png"},
      {"jpg", "image/jpeg"},
      {"jpeg", "image/jpeg"},
      {"svg", "image/svg+xml"},
      {"json", "application/json"},
      {"map", "application/json"},
      {"woff2", "font/woff2"},
      {"ico", "image/x-icon"},
      {"txt", "text/plain; charset=utf-8"},
      {"wasm", "application/wasm"},
  };
  for (const Type& t : kTypes)
    if (ext == t.ext) return t.mime;
  return "application/octet-stream";
}

StaticFile StaticFiles::Open(std::string_view path) const {
  if (root_.empty()) return {404, "no static files are served"};
  if (path.empty() || path[0] != '/') return {400, "path must start with '/'"};
  if (path.size() > kMaxStaticPathBytes)
    return {400, "path longer than " + std::to_string(kMaxStaticPathBytes) + " bytes"};
  for (const char c : path) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) return {400, "path holds a control character"};
    if (c == '\\') return {400, "path holds a backslash"};
  }
  // Segments of the part after the leading '/'; a trailing '/' names the
  // folder's index.html.
  std::vector<std::string_view> segments;
  std::string_view rest = path.substr(1);
  while (!rest.empty()) {
    const size_t slash = rest.find('/');
    const std::string_view seg = rest.substr(0, slash);
    if (seg.empty()) return {400, "path holds an empty segment ('//')"};
    if (seg == "." || seg == "..") return {400, "path holds a '.' or '..' segment"};
    if (seg[0] == '.') return {404, "not found"};
    segments.push_back(seg);
    if (slash == std::string_view::npos) break;
    rest.remove_prefix(slash + 1);
  }
  const bool folder = path.back() == '/';
  std::string relative;
  for (const std::string_view seg : segments) {
    if (!relative.empty()) relative += '/';
    relative += seg;
  }
  if (folder) relative += relative.empty() ? "index.html" : "/index.html";

  const std::string real_root = RealPath(root_);
  if (real_root.empty()) return {404, "not found (the console's static folder is missing)"};
  const std::string real = RealPath(real_root + "/" + relative);
  if (real.empty() || !Inside(real, real_root)) return {404, "not found"};

  StaticFile out;
  out.fd_ = ::open(real.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK);
  if (out.fd_ < 0) return {404, "not found"};
  struct stat st {};
  if (::fstat(out.fd_, &st) != 0 || !S_ISREG(st.st_mode)) return {404, "not found"};
  if (static_cast<uint64_t>(st.st_size) > max_file_bytes_)
    return {403, "file larger than the " + std::to_string(max_file_bytes_) + " bytes served"};
  // Back to blocking reads: a regular file, read by file_body in chunks.
  const int flags = ::fcntl(out.fd_, F_GETFL);
  if (flags >= 0) (void)::fcntl(out.fd_, F_SETFL, flags & ~O_NONBLOCK);
  out.status = 200;
  out.size = static_cast<uint64_t>(st.st_size);
  out.content_type = ContentType(relative);
  return out;
}

}  // namespace cvbar
