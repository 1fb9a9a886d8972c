// cvbar-brick: volume -> brick store (see brick_app.h).
#include "client/brick/brick_app.h"

int main(int argc, char** argv) { return cvbar::BrickAppMain(argc, argv); }
