#include <glog/logging.h>
#include <gtest/gtest.h>

int main(int argc, char** argv) {
  google::InitGoogleLogging(argv[0]);
  FLAGS_logtostderr = true;
  FLAGS_minloglevel = 2;  // errors only; tests assert on returned statuses
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
