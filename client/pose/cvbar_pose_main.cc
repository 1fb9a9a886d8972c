// cvbar-pose: command-line client of cvbar-trackd's pose service (see pose_cli.h).
#include "client/pose/pose_cli.h"

int main(int argc, char** argv) { return cvbar::PoseCliMain(argc, argv); }
