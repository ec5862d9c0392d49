// The tools' shared helpers (apps/): flag checks, the output helper, readable numbers
// and messages.

#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "apps/flag_checks.h"
#include "apps/output_file.h"
#include "apps/tool.h"

namespace csslam {
namespace {

std::string Read(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

class OutputFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("tool_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  int Entries() const {
    return static_cast<int>(std::distance(std::filesystem::directory_iterator(dir_),
                                          std::filesystem::directory_iterator()));
  }
  std::filesystem::path dir_;
};

TEST(ToolTest, DoublesPrintAsTheShortestTextThatReadsBack) {
  EXPECT_EQ(ShortestDouble(1e-12), "1e-12");
  EXPECT_EQ(ShortestDouble(0.01), "0.01");
  EXPECT_EQ(ShortestDouble(3600), "3600");
  EXPECT_EQ(ShortestDouble(0.1 + 0.2), "0.30000000000000004");
}

TEST(ToolTest, BinaryBytesAreEscapedAndUtf8IsKept) {
  EXPECT_EQ(Printable("tag '\x01\xff\x1b[31m'"), "tag '\\x01\\xff\\x1b[31m'");
  EXPECT_EQ(Printable("r\xc3\xa9sum\xc3\xa9\tok\n"), "r\xc3\xa9sum\xc3\xa9\tok\n");
  EXPECT_EQ(Printable("cut \xc3"), "cut \\xc3");
}

TEST(ToolTest, FlagChecksNameTheFlagAndTheValue) {
  FlagChecks checks;
  checks.Int("separator_size", 0, 1, 100000)
      .Int("poses_per_step", 2147483646, 1, 1000000)
      .Real("comm_lag_s", -1.0, 0.0, 3600.0)
      .Real("step_period_s", 0.0, 0.0, 3600.0, /*above_min=*/true)
      .Real("server_function_tolerance", std::nan(""), 0.0, 1.0)
      .OneOf("runtime", "quantum", {"simulated", "threaded"});
  EXPECT_FALSE(checks.ok());
  testing::internal::CaptureStderr();
  EXPECT_EQ(checks.Report(), kExitUsage);
  const std::string errors = testing::internal::GetCapturedStderr();
  for (const char* expected :
       {"--separator_size must be in [1, 100000], got 0",
        "--poses_per_step must be in [1, 1000000], got 2147483646",
        "--comm_lag_s must be a finite number in [0, 3600], got -1",
        "--step_period_s must be a finite number in (0, 3600], got 0",
        "--server_function_tolerance must be a finite number in [0, 1], got nan",
        "--runtime must be one of simulated, threaded, got 'quantum'"}) {
    EXPECT_NE(errors.find(expected), std::string::npos) << expected << "\n" << errors;
  }
}

TEST(ToolTest, ListsAreCheckedEntryByEntry) {
  FlagChecks checks;
  std::vector<std::int64_t> sizes;
  std::vector<double> lags;
  checks.IntList("sweep_separator_sizes", "50,100", 1, 100000, &sizes)
      .RealList("sweep_comm_lag_s", "0,0.1", 0.0, 3600.0, &lags);
  EXPECT_TRUE(checks.ok());
  EXPECT_EQ(sizes, (std::vector<std::int64_t>{50, 100}));
  EXPECT_EQ(lags, (std::vector<double>{0.0, 0.1}));
  checks.IntList("sweep_separator_sizes", "50,,x", 1, 100000, &sizes);
  EXPECT_FALSE(checks.ok());
}

TEST_F(OutputFileTest, AnOutputFileIsReplacedWholeAndNoTemporaryStays) {
  const std::string path = Path("out.json");
  ASSERT_TRUE(WriteOutputFile(path, "first version, longer\n").ok());
  ASSERT_TRUE(WriteOutputFile(path, "second\n").ok());
  EXPECT_EQ(Read(path), "second\n");
  EXPECT_EQ(Entries(), 1);
}

TEST_F(OutputFileTest, AFailedWriteNamesTheFileAndLeavesNothing) {
  const Status missing = WriteOutputFile(Path("no/such/folder/out.csv"), "x");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find("no/such/folder/out.csv"), std::string::npos);
  const Status full = WriteOutputFile("/dev/full", "x");
  ASSERT_FALSE(full.ok());
  EXPECT_NE(full.message().find("cannot write /dev/full: No space left on device"),
            std::string::npos)
      << full.message();
  const Status folder = WriteOutputFile(dir_.string(), "x");
  EXPECT_FALSE(folder.ok());
  EXPECT_EQ(Entries(), 0);
}

TEST_F(OutputFileTest, ProbesFindUnwritablePathsBeforeAnyWork) {
  EXPECT_TRUE(ProbeOutputFile(Path("new.json")).ok());
  EXPECT_TRUE(ProbeOutputFile("/dev/null").ok());
  EXPECT_FALSE(ProbeOutputFile(Path("missing/new.json")).ok());
  EXPECT_FALSE(ProbeOutputFile(dir_.string()).ok());
  EXPECT_TRUE(ProbeOutputDir(Path("a/b")).ok());
  EXPECT_TRUE(std::filesystem::is_directory(Path("a/b")));
  EXPECT_FALSE(ProbeOutputDir("/dev/null/x").ok());
  EXPECT_EQ(Entries(), 1);  // a/, made by the probe; no probe file left
}

TEST_F(OutputFileTest, JsonKeepsTypesAndWritesNonFiniteAsNull) {
  nlohmann::ordered_json json;
  json["int"] = 300;
  json["flag"] = false;
  json["nan"] = std::nan("");
  ASSERT_TRUE(WriteJsonFile(Path("x.json"), json).ok());
  const nlohmann::json back = nlohmann::json::parse(Read(Path("x.json")));
  EXPECT_TRUE(back["int"].is_number_integer());
  EXPECT_TRUE(back["flag"].is_boolean());
  EXPECT_TRUE(back["nan"].is_null());
}

}  // namespace
}  // namespace csslam
