// systemd readiness without libsystemd: the sd_notify(3) protocol is one
// datagram of "KEY=VALUE\n..." text sent to the AF_UNIX datagram socket
// named by $NOTIFY_SOCKET, which a Type=notify unit sets (server/trackd/
// systemd/cvbar-trackd.service). A name starting with '@' is an abstract
// socket (the '@' stands for the leading NUL byte).
//
//   NotifySystemd("READY=1\nSTATUS=serving cvbar.v1 on 127.0.0.1:7700");
//   ...
//   NotifySystemd("STOPPING=1");
//
// The daemon sends READY=1 once the pose server listens (Daemon::Run) and
// STOPPING=1 when it begins to stop; without a service manager nothing is
// sent. Written here rather than linking libsystemd: a dozen lines against
// one more runtime dependency of the package.
#pragma once

#include <string>

#include "server/base/status.h"

namespace cvbar {

// Sends `state` to $NOTIFY_SOCKET. OK and nothing sent when the variable is
// unset or empty (not run by systemd); INVALID_ARGUMENT when it is neither
// an absolute path nor '@'-abstract or longer than a socket address holds;
// UNAVAILABLE naming the socket when the datagram cannot be sent.
Status NotifySystemd(const std::string& state);

}  // namespace cvbar
