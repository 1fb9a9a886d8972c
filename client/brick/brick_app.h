// cvbar-brick: the brick store preprocessor's command line (see client/brick/README.md).
//
//   cvbar-brick IN OUT.cvbs [--brick N] [--codec lz4|zstd|png|none] ...
//   cvbar-brick --procedural 2048 - big.cvbs
//
// Exit status 0 on success, 1 on a runtime failure (one line naming the file;
// out of memory included), 2 on a usage error. SIGINT, SIGTERM and SIGHUP
// remove the temporary, print "cvbar-brick: OUT: interrupted, not written"
// and end it by that signal (128 + signal); OUT is never left half-written.
#pragma once

namespace cvbar {

int BrickAppMain(int argc, char** argv);

}  // namespace cvbar
