// cvbar-pose: command-line client of cvbar-trackd's pose service, for
// scripts and people.
//
//   cvbar-pose [--connect HOST:PORT] [--timeout MS] COMMAND [ARGS] [--json]
//     list | get NAME [--at NS] | watch [--count N] | stats | world |
//     teach --camera I --rect X,Y,W,H --marker NAME | set KEY VALUE | params
//   [--token-file FILE] (else $CVBAR_TOKEN): the token a server may require
//
// Human-readable output by default; --json prints one JSON object per line
// (metres, quaternions (w,x,y,z), CLOCK_MONOTONIC ns). `watch --udp` ends
// with one line on stderr, PoseClient::StreamStats:
//   cvbar-pose: watch: N frames (M by UDP), L lost, S late, R resynced, J rejected
// (J: datagrams dropped unread; ", fell back to TCP" when no datagram came). Usage errors show
// before any connection is made. Exit status: 0 success, 1 the command failed
// (no server, unknown object, server error: "cvbar-pose: get: no object named
// 'foo'"), 2 bad usage (server/base/cli.h: one line naming the option).
//
//   int main(int argc, char** argv) { return cvbar::PoseCliMain(argc, argv); }
#pragma once

namespace cvbar {

int PoseCliMain(int argc, const char* const* argv);

}  // namespace cvbar
