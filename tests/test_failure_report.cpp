// What a batch run prints about its failed flights (batch/failure_report.hpp): each distinct
// error once with its count, in path order, while results.jsonl keeps every flight's own.
#include <catch2/catch.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "lever/batch/batch.hpp"
#include "lever/batch/failure_report.hpp"
#include "lever/error_status.hpp"
#include "support/run_command.hpp"

namespace fs = std::filesystem;
using lever::FlightFailure;

TEST_CASE("failure report: one line per distinct error, with the count, in path order", "[batch][failures]") {
  std::vector<FlightFailure> failures;
  // Pushed out of order, as the workers finish.
  for (int k : {3, 1, 4, 0, 2}) {
    const std::string path = fmt::format("arc/f{}.csv", k);
    failures.push_back({static_cast<std::size_t>(k), path, path + ": its '# rocket: ../r.toml' is no rocket file"});
  }
  failures.push_back({7, "arc/g.csv", "arc/g.csv:3:2: non-numeric value 'x' in column pitch_mrad"});
  failures.push_back({5, "arc/e.csv", "arc/r.toml:4:1: invalid TOML: oops"});  // names another file
  failures.push_back({6, "arc/e2.csv", "arc/r.toml:4:1: invalid TOML: oops"});
  const std::vector<std::string> lines = lever::failure_report_lines(failures, 20, "out/summary.csv");
  const std::vector<std::string> expected{
      "5 flights failed the same way, e.g. arc/f0.csv: its '# rocket: ../r.toml' is no rocket file",
      "2 flights failed the same way, e.g. arc/e.csv: arc/r.toml:4:1: invalid TOML: oops",
      "arc/g.csv:3:2: non-numeric value 'x' in column pitch_mrad",
  };
  CHECK(lines == expected);
  // The same error at another line of another file is another failure.
  CHECK(lever::failure_reason({0, "a.csv", "a.csv:3:2: bad"}) != lever::failure_reason({1, "b.csv", "b.csv:4:2: bad"}));
  CHECK(lever::failure_reason({0, "a.csv", "a.csv:3:2: bad"}) == lever::failure_reason({1, "b.csv", "b.csv:3:2: bad"}));
}

TEST_CASE("failure report: after the cap, one line points at summary.csv", "[batch][failures]") {
  std::vector<FlightFailure> failures;
  for (std::size_t k = 0; k < 30; ++k) {
    const std::string path = fmt::format("f{:02}.csv", k);
    failures.push_back({k, path, fmt::format("{}:{}:1: bad", path, k + 1)});  // 30 different lines: 30 reasons
  }
  const std::vector<std::string> lines = lever::failure_report_lines(failures, 20, "out/summary.csv");
  REQUIRE(lines.size() == 21);
  CHECK(lines[0] == "f00.csv:1:1: bad");
  CHECK(lines[19] == "f19.csv:20:1: bad");
  CHECK(lines[20] == "10 more kinds of failure; every flight's error is in out/summary.csv");
  CHECK(lever::failure_report_lines({}, 20, "out/summary.csv").empty());
}

TEST_CASE("batch: an archive of copied records reports the rocket error once, with the count, exit 5",
          "[batch][failures][cli]") {
  const fs::path dir = lever::test::scratch_dir("copied-archive");
  const std::string record = lever::test::slurp(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv");
  const fs::path archive = dir / "copied";
  fs::create_directories(archive);
  for (int k = 1; k <= 20; ++k) std::ofstream(archive / fmt::format("f{:02}.csv", k), std::ios::binary) << record;
  for (const char* jobs : {"1", "2"}) {
    INFO("--jobs " << jobs);
    const fs::path out = dir / fmt::format("out{}", jobs);
    const lever::test::CommandResult r = lever::test::run_tool(
        "lever-fit", fmt::format("batch '{}' -o '{}' --jobs {} --progress none", archive.string(), out.string(), jobs));
    INFO(r.err);
    CHECK(r.exit_code == lever::kExitSomeFailed);
    std::vector<std::string> lines;
    std::istringstream err(r.err);
    for (std::string l; std::getline(err, l);) lines.push_back(l);
    REQUIRE(lines.size() == 2);  // the one report line, and the run's last line
    const std::string a = archive.string();
    CHECK(lines[0] == "lever-fit: 20 flights failed the same way, e.g. " + a + "/f01.csv: its '# rocket: ../gem8.toml' "
                      "is no rocket file and no preset (gem7, gem8): tried " + a + "/../gem8.toml, relative to the "
                      "CSV's folder " + a + "; give the rocket with --rocket NAME|FILE (e.g. --rocket gem8), or "
                      "correct the '# rocket:' line");
    CHECK(lines[1].find("20 flights: 0 ok, 20 failed") != std::string::npos);
    // Each flight's own record keeps its own path in its error.
    std::ifstream results(out / "results.jsonl");
    int n = 0;
    for (std::string l; std::getline(results, l); ++n) {
      const nlohmann::json j = nlohmann::json::parse(l);
      CHECK(j["error"].get<std::string>().rfind(j["path"].get<std::string>() + ": its '# rocket: ../gem8.toml'", 0) == 0);
    }
    CHECK(n == 20);
  }
  // The suggested flag fits them all.
  const lever::test::CommandResult fixed = lever::test::run_tool(
      "lever-fit",
      fmt::format("batch '{}' -o '{}' --rocket gem8 --progress none", archive.string(), (dir / "fixed").string()));
  INFO(fixed.err);
  CHECK(fixed.exit_code == 0);
}
