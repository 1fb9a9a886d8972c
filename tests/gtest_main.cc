// Test main for every cvbar gtest binary: seeds the C random generator from
// gtest's --gtest_random_seed so a failing randomised test can be replayed.
#include <gtest/gtest.h>

#include <cstdlib>

#include "server/base/log.h"

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  int seed = testing::GTEST_FLAG(random_seed);
  if (seed == 0) seed = 20061;
  std::srand(static_cast<unsigned>(seed));
  cvbar::InitLogFromEnv();
  return RUN_ALL_TESTS();
}
