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

// The whole file. NOT_FOUND when it cannot be opened, DATA_LOSS on a read error.
Result<std::string> ReadFile(const std::string& path);

}  // namespace cvbar
