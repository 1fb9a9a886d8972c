// cvbar-trackd: the tracking daemon. Parses options and runs the daemon.
#include "server/trackd/daemon.h"

int main(int argc, char** argv) { return cvbar::TrackdMain(argc, argv); }
