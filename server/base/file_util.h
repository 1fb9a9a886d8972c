// Small file helpers. Every file cvbar writes goes through WriteFileAtomic, so
// a reader sees either the old file or the whole new one, never a mix, even
// after a crash or a power cut.
//
// How: the bytes go to a fresh temporary "<path>.tmp.<16 random hex digits>"
// in the same folder (created with O_CREAT|O_EXCL|O_NOFOLLOW, so a file or
// symlink planted there is never opened: the name is retried instead), which
// is fsynced, renamed over <path>, and then the folder is fsynced so that the
// rename itself is durable. The file keeps the old file's permission bits; a
// new file gets 0666 & ~umask, as a plain open would. On any failure before
// the rename the temporary is removed and <path> is left untouched.
//
//   CVBAR_RETURN_IF_ERROR(WriteFileAtomic("rig.yaml", yaml, [](const std::string& p) {
//     return LoadRig(p).status();  // read it back with the real parser
//   }));
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <string_view>

#include "server/base/status.h"

namespace cvbar {

// Replaces <path> with <bytes> atomically (above). Fails with NOT_FOUND when
// the folder is missing, PERMISSION_DENIED when it is not writable, DATA_LOSS
// when a write or fsync fails, UNAVAILABLE otherwise; every message names
// <path>.
Status WriteFileAtomic(const std::string& path, std::string_view bytes);

// As above, but once the temporary is written and fsynced, validate(temp_path)
// reads it back (with the parser that will read <path>). A non-OK status
// aborts: the temporary is removed, <path> is untouched, and the validator's
// code comes back with a message "<path>: not replaced: <its message>".
Status WriteFileAtomic(const std::string& path, std::string_view bytes,
                       const std::function<Status(const std::string& written_path)>& validate);

// After renaming a file to <path>: fsyncs its folder, so the rename itself
// survives a power cut (WriteFileAtomic's last step; the brick writer's too).
// A file system that cannot fsync a folder (EINVAL) counts as done; otherwise
// the status names <path> and the folder ("replaced, but fsync of F failed").
Status SyncFolderAfterRename(const std::string& path);

// The whole file, at most max_bytes of it: the read stops one byte past the
// limit, so a huge file, a device (/dev/zero reports size 0 and never ends) or
// a growing file fails fast without the memory ever being allocated; st_size
// is not trusted. Callers pass a limit that fits what they read (a config, a
// table); the default suits a hand-written text file. NOT_FOUND when it cannot
// be opened, RESOURCE_EXHAUSTED "<path>: larger than N bytes" past the limit,
// DATA_LOSS on a read error.
inline constexpr size_t kDefaultMaxFileBytes = size_t{16} << 20;  // 16 MiB
Result<std::string> ReadFile(const std::string& path, size_t max_bytes = kDefaultMaxFileBytes);

// The same bounded read from a descriptor the caller opened (and checked,
// e.g. with fstat) and still owns: everything up to end of file, at most
// max_bytes, read in chunks from the current offset and retried on EINTR.
// `name` names it in errors: RESOURCE_EXHAUSTED "<name>: larger than N
// bytes" as soon as a chunk would pass the limit (the rest is not read),
// DATA_LOSS "<name>: read failed: <strerror>" (EAGAIN included, for a
// non-blocking descriptor with nothing to read). ReadFile is this on the
// file it opens.
Result<std::string> ReadFd(int fd, size_t max_bytes, const std::string& name);

}  // namespace cvbar
