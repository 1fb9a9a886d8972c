#include "server/net/access.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <set>
#include <sstream>
#include <utility>

#include "server/base/file_util.h"

namespace cvbar {

const char* RoleName(Role role) {
  switch (role) {
    case Role::kNone:
      return "none";
    case Role::kRead:
      return "read";
    case Role::kControl:
      return "control";
  }
  return "none";
}

Result<TokenTable> ParseTokens(const std::string& text, const std::string& where) {
  TokenTable table;
  table.path = where;
  std::set<std::string> seen;
  std::istringstream in(text);
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::string role, token, name, extra;
    if (!(words >> role)) continue;  // blank or comment
    const std::string at = where + ":" + std::to_string(n) + ": ";
    AccessToken t;
    if (role == "read") {
      t.role = Role::kRead;
    } else if (role == "control") {
      t.role = Role::kControl;
    } else {
      return InvalidArgument(at + "role must be 'read' or 'control', got '" + role + "'");
    }
    if (!(words >> token)) return InvalidArgument(at + "missing token after the role");
    if (token.size() < kMinTokenChars)  // the token itself is never echoed
      return InvalidArgument(at + "token too short (" + std::to_string(token.size()) +
                             " characters, need >= " + std::to_string(kMinTokenChars) + ")");
    if (token.size() > kMaxTokenChars)
      return InvalidArgument(at + "token too long (" + std::to_string(token.size()) +
                             " characters, at most " + std::to_string(kMaxTokenChars) + ")");
    if (words >> name && words >> extra)
      return InvalidArgument(at + "expected 'ROLE TOKEN [NAME]', got more words");
    if (!seen.insert(token).second) return InvalidArgument(at + "token listed twice");
    t.token = std::move(token);
    t.name = std::move(name);
    table.tokens.push_back(std::move(t));
  }
  if (table.tokens.empty())
    return InvalidArgument(where + ": no tokens (expected 'ROLE TOKEN [NAME]' lines)");
  return table;
}

Result<TokenTable> LoadTokenFile(const std::string& path) {
  // One descriptor for every check and the read: nothing can be swapped in
  // between, and a symlink (the last component) is refused, not followed.
  // O_NONBLOCK: opening a FIFO must not wait for a writer.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) {
    if (errno == ELOOP) return InvalidArgument(path + ": is a symlink; name the token file itself");
    return NotFound(path + ": cannot read the token file");
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) return NotFound(path + ": cannot read the token file");
  if (!S_ISREG(st.st_mode)) return InvalidArgument(path + ": not a regular file");
  if (st.st_uid != ::geteuid())
    return Status(StatusCode::kPermissionDenied,
                  path + ": owned by uid " + std::to_string(st.st_uid) +
                      ", not by this daemon's user (uid " + std::to_string(::geteuid()) + ")");
  if ((st.st_mode & 0077) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    return Status(StatusCode::kPermissionDenied,
                  path + ": mode " + mode + " lets group or others read it; chmod 600 " + path);
  }
  // st_size refuses a large file before any read; ReadFd's bound (the file
  // may grow) refuses one that grew, without reading it whole.
  const std::string too_large =
      path + ": larger than " + std::to_string(kMaxTokenFileBytes) + " bytes, not a token file";
  if (st.st_size > static_cast<off_t>(kMaxTokenFileBytes)) return InvalidArgument(too_large);
  Result<std::string> read = ReadFd(fd, kMaxTokenFileBytes, path);
  if (!read.ok()) {
    if (read.status().code() == StatusCode::kResourceExhausted) return InvalidArgument(too_large);
    return NotFound(path + ": cannot read the token file");
  }
  const std::string text = std::move(read).value();
  return ParseTokens(text, path);
}

bool ConstantTimeEquals(std::string_view a, std::string_view b) {
  // Walk the longer length; bytes past the end of the shorter string read
  // as 0 and the length difference is folded in, so there is no early exit.
  const size_t n = a.size() > b.size() ? a.size() : b.size();
  volatile uint8_t diff = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < n; ++i) {
    const uint8_t x = i < a.size() ? static_cast<uint8_t>(a[i]) : 0;
    const uint8_t y = i < b.size() ? static_cast<uint8_t>(b[i]) : 0;
    diff = diff | static_cast<uint8_t>(x ^ y);
  }
  return diff == 0;
}

const AccessToken* MatchToken(const TokenTable& table, std::string_view presented) {
  // Before any comparison: no entry is longer, and the walk below costs
  // the presented length for every entry.
  if (presented.size() > kMaxTokenChars) return nullptr;
  const AccessToken* found = nullptr;
  for (const AccessToken& t : table.tokens) {  // no break: every entry costs the same
    const bool eq = ConstantTimeEquals(t.token, presented);
    if (eq) found = &t;
  }
  return found;
}

}  // namespace cvbar
