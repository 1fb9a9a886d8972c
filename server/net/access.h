// Access control of the pose service: who may read poses and who may change
// the daemon (module server/net, target cvbar_net).
//
// A token file lists the secrets a client may present, one per line:
//
//   # ROLE     TOKEN (>= 16 characters, no spaces)   [NAME]
//   control    3q2+7w0pZ8mVh1aKx9bQ4cLr               operator
//   read       Yt5nR0u2Wj8sXe1Fq7Gd3Hk6               lobby-display
//
// Roles: `read` may subscribe and query; `control` may also Teach and
// SetParameter (anything that changes the daemon). `#` starts a comment,
// blank lines are skipped. Errors name file:line.
//
// The file is opened once, without following a symlink (O_NOFOLLOW), and
// every check is made on that open descriptor (fstat), so it cannot be
// swapped between the check and the read: it must be a regular file, owned
// by the daemon's user, not readable by group or others (mode & 0077 == 0),
// and at most kMaxTokenFileBytes long (read with that limit, never whole).
// LoadTokenFile refuses anything else naming the file, so a secret is never
// left readable by others by accident.
//
// Tokens are compared in constant time: MatchToken compares the presented
// token against every entry, byte by byte over the longer of the two, with
// no early exit, so the time taken does not tell how much of a guess was
// right (it tells only the number and the lengths of the entries). Tokens
// are [kMinTokenChars, kMaxTokenChars] long; a presented token longer than
// kMaxTokenChars is refused before any comparison, so a client cannot make
// the network thread walk a 1 MiB guess against every entry.
//
//   CVBAR_ASSIGN_OR_RETURN(TokenTable table, LoadTokenFile("/etc/cvbar/tokens"));
//   if (const AccessToken* t = MatchToken(table, presented)) role = t->role;
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

enum class Role { kNone, kRead, kControl };  // ordered: a higher role may do what a lower may
const char* RoleName(Role role);             // "none", "read", "control"

struct AccessToken {
  Role role = Role::kRead;
  std::string token;
  std::string name;  // optional label, for logs ("operator"); never the token
};

struct TokenTable {
  std::string path;  // where it was read from, for messages
  std::vector<AccessToken> tokens;
};

constexpr size_t kMinTokenChars = 16;
constexpr size_t kMaxTokenChars = 256;
constexpr size_t kMaxTokenFileBytes = size_t{1} << 20;  // 1 MiB: a few lines are a token file

// Parses token file text; `where` names it in errors
// ("tokens:3: role must be 'read' or 'control', got 'admin'"). At least one
// token, each [kMinTokenChars, kMaxTokenChars] long; a token listed twice is
// an error (its role would be ambiguous).
Result<TokenTable> ParseTokens(const std::string& text, const std::string& where);
// Opens (O_NOFOLLOW), checks (fstat of that descriptor) and parses a file.
// NOT_FOUND: cannot be opened; INVALID_ARGUMENT: a symlink, not a regular
// file, or larger than kMaxTokenFileBytes; PERMISSION_DENIED: owned by
// another user, or readable by group or others
// ("tokens: mode 0644 lets group or others read it; chmod 600 tokens").
Result<TokenTable> LoadTokenFile(const std::string& path);

// Constant-time equality (time depends only on the longer length).
bool ConstantTimeEquals(std::string_view a, std::string_view b);
// The entry whose token equals `presented`, or null; every entry is compared.
// Null at once, comparing nothing, when `presented` is longer than
// kMaxTokenChars (no entry can be).
const AccessToken* MatchToken(const TokenTable& table, std::string_view presented);

}  // namespace cvbar
