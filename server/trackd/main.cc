// cvbar-trackd: the tracking daemon. Parses options and runs the daemon (see trackd_cli.h).
#include "server/trackd/trackd_cli.h"

int main(int argc, char** argv) { return cvbar::TrackdMain(argc, argv); }
