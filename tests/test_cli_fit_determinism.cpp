// Determinism of the lever-fit command (issue 14): the same input gives the same bytes on every
// run, for a refused degenerate record (the refusal itself must not vary) and for the GEM 8
// fit, and an input over the size limit is refused before it is read.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <string>

#include "support/run_command.hpp"

namespace {

std::string dataset(const char* name) { return std::string(LEVER_SOURCE_DIR) + "/datasets/" + name; }

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n' ? 1 : 0;
  return n;
}

}  // namespace

TEST_CASE("lever-fit: issue 14's 7-sample record gives the same refusal in 20 runs", "[cli][determinism]") {
  const auto dir = lever::test::scratch_dir("degenerate7");
  const auto file = dir / "degenerate7.csv";
  std::ofstream(file) << "# rocket: gem8\ntime_ms,pitch_mrad,yaw_mrad\n0,1,\n1,2,\n2,3,\n3,4,\n4,5,\n5,6,\n6,7,\n";
  const lever::test::CommandResult first = lever::test::run_tool("lever-fit", file.string());
  INFO(first.err);
  CHECK(first.exit_code == 4);
  CHECK(first.out.empty());
  CHECK(lines(first.err) == 1);
  CHECK(first.err == "lever-fit: " + file.string() +
                         ": fit failed: 7 pitch samples over 6 ms cannot determine 6 parameters: the record is "
                         "shorter than one bending period (10.8 ms)\n");
  for (int run = 1; run < 20; ++run) {
    const lever::test::CommandResult again = lever::test::run_tool("lever-fit", file.string() + " --json");
    CHECK(again.exit_code == first.exit_code);
    CHECK(again.out == first.out);
    CHECK(again.err == first.err);
  }
}

TEST_CASE("lever-fit: the GEM 8 fit prints the same bytes every run", "[cli][determinism]") {
  const std::string args = dataset("gem8/lever.csv") + " --json --method both";
  const lever::test::CommandResult first = lever::test::run_tool("lever-fit", args);
  REQUIRE(first.exit_code == 0);
  for (int run = 1; run < 5; ++run) {
    const lever::test::CommandResult again = lever::test::run_tool("lever-fit", args);
    CHECK(again.exit_code == 0);
    CHECK(again.out == first.out);
  }
}

TEST_CASE("lever-fit: a record over the sample limit is refused, and --max-samples raises it", "[cli][limits]") {
  const auto dir = lever::test::scratch_dir("limits");
  const auto file = dir / "long.csv";
  {
    std::ofstream f(file);
    f << "# rocket: gem8\ntime_ms,pitch_mrad,yaw_mrad\n";
    for (int i = 0; i < 2000; ++i) f << i * 0.125 << ',' << 1.0 + 0.001 * (i % 7) << ',' << 0.001 * (i % 5) << '\n';
  }
  // 2000 samples per channel against a limit of 1000: refused while parsing, at line 1003
  // (2 header lines, then the 1001st row), naming the limit and the flag.
  const lever::test::CommandResult r = lever::test::run_tool("lever-fit", file.string() + " --max-samples 1000");
  INFO(r.err);
  CHECK(r.exit_code == 3);
  CHECK(r.out.empty());
  CHECK(lines(r.err) == 1);
  CHECK(r.err.find(":1003:1: more than 1000 pitch samples") != std::string::npos);
  // The remedy is said in the data's terms (the library names no flag; --help names --max-samples).
  CHECK(r.err.find("a larger sample limit raises") != std::string::npos);
  // A file larger than 160 bytes per permitted sample is refused before it is read.
  const lever::test::CommandResult big = lever::test::run_tool("lever-fit", file.string() + " --max-samples 100");
  CHECK(big.exit_code == 3);
  CHECK(big.err.find("exceeds the limit of 16000 bytes") != std::string::npos);
  // Raised, the same file is read (whatever the fit then says of it, it is not an input error).
  const lever::test::CommandResult ok = lever::test::run_tool("lever-fit", file.string() + " --max-samples 2000");
  CHECK(ok.exit_code != 3);
}
