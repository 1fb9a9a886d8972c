// cvbar-trackd's command line and its one entry point (the options:
// `cvbar-trackd --help`, server/trackd/README.md).
//
//   cvbar-trackd [--config FILE] [--bind ADDR] [--port N] [--offline] ...
//
// Parses the options, loads the config (the embedded default without
// --config), applies the flags over it and runs the Daemon (daemon.h) until
// the source ends or SIGINT / SIGTERM stops it. Exit status: 0 ok (also after
// --help, the --print-* options and a --check-config that passed), 1 the
// config or the run failed (one line naming the file or field), 2 bad usage
// (server/base/cli.h: one line naming the option).
//
//   int main(int argc, char** argv) { return cvbar::TrackdMain(argc, argv); }
#pragma once

namespace cvbar {

int TrackdMain(int argc, char** argv);

}  // namespace cvbar
