// The plausibility warnings as a user meets them (docs/quality.md): GEM 8's shipped record in
// degrees under its _mrad header, and GEM 8's rocket file with the spin in Hz or off by 2x,
// warn on the fit and on diagnose, in the text and in JSON `warnings`, with exit status 0.
#include <catch2/catch.hpp>

#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "support/gem8_toml.hpp"
#include "support/run_command.hpp"

namespace {

std::string gem8_record() { return std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv"; }

/// The shipped record with every angle cell converted from mrad to degrees (the header kept).
std::string record_in_degrees(const std::filesystem::path& dir) {
  std::istringstream in(lever::test::slurp(gem8_record()));
  std::ostringstream out;
  std::string line;
  bool header_seen = false;
  while (std::getline(in, line)) {
    if (line.starts_with('#') || !header_seen) {
      if (line.starts_with("# rocket:")) continue;
      header_seen = header_seen || !line.starts_with('#');
      out << line << '\n';
      continue;
    }
    std::istringstream cells(line);
    std::string cell;
    std::string row;
    for (int c = 0; std::getline(cells, cell, ','); ++c) {
      if (c > 0) row += ',';
      if (c == 0 || cell.empty()) {
        row += cell;
      } else {
        std::ostringstream v;
        v.precision(8);
        v << std::stod(cell) * 180.0 / 3.141592653589793 / 1000.0;
        row += v.str();
      }
    }
    if (line.back() == ',') row += ',';
    out << row << '\n';
  }
  const auto path = dir / "degrees.csv";
  std::ofstream(path) << out.str();
  return path.string();
}

std::string gem8_with_spin(const std::filesystem::path& dir, const std::string& name, const std::string& spin) {
  std::string toml = lever::test::kGem8Toml;
  const std::string key = "spin_rate_rad_s = 188.4956";
  toml.replace(toml.find(key), key.size(), "spin_rate_rad_s = " + spin);
  const auto path = dir / name;
  std::ofstream(path) << toml;
  return path.string();
}

bool any_warning_has(const nlohmann::json& j, const std::string& text) {
  for (const auto& w : j["warnings"])
    if (w.get<std::string>().find(text) != std::string::npos) return true;
  return false;
}

bool has_finding(const nlohmann::json& j, const std::string& kind) {
  for (const auto& f : j["data_quality"])
    if (f["kind"] == kind) return true;
  return false;
}

/// Both commands, text and JSON: exit 0, the warning's words in the text and in `warnings`.
void check_warns(const std::string& args, const std::string& kind, const std::string& words) {
  for (const std::string command : {"", "diagnose "}) {
    CAPTURE(command, args);
    const auto text = lever::test::run_tool("lever-fit", command + args);
    INFO(text.err);
    CHECK(text.exit_code == 0);
    CHECK(text.out.find(words) != std::string::npos);
    const auto json = lever::test::run_tool("lever-fit", command + args + " --json");
    REQUIRE(json.exit_code == 0);
    const auto j = nlohmann::json::parse(json.out);
    CHECK(j["schema"] == (command.empty() ? "lever-fit/3" : "lever-fit-diagnose/3"));
    CHECK(any_warning_has(j, words));
    CHECK(has_finding(j, kind));
  }
}

}  // namespace

TEST_CASE("angles in degrees under a _mrad header warn on the fit and on diagnose, exit 0", "[cli][quality]") {
  const auto dir = lever::test::scratch_dir("quality-degrees");
  check_warns(record_in_degrees(dir) + " --rocket gem8", "noise_level", "degrees");
}

TEST_CASE("a rocket spin in Hz warns on the fit and on diagnose, exit 0", "[cli][quality]") {
  const auto dir = lever::test::scratch_dir("quality-spin-hz");
  check_warns(gem8_record() + " --rocket " + gem8_with_spin(dir, "gem8-hz.toml", "30.0"), "spin_contradicted",
              "spin in Hz");
}

TEST_CASE("a rocket spin off by 2x is flagged", "[cli][quality]") {
  const auto dir = lever::test::scratch_dir("quality-spin-2x");
  for (const std::string spin : {"376.99", "94.25"}) {
    CAPTURE(spin);
    const auto r = lever::test::run_tool("lever-fit", gem8_record() + " --json --rocket " +
                                                          gem8_with_spin(dir, "gem8-" + spin + ".toml", spin));
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    CHECK(has_finding(nlohmann::json::parse(r.out), "spin_contradicted"));
  }
}

TEST_CASE("the shipped GEM 8 record and rocket raise no data-quality finding", "[cli][quality]") {
  const auto r = lever::test::run_tool("lever-fit", gem8_record() + " --json");
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(r.out);
  CHECK(j["data_quality"].empty());
  CHECK(j["data_quality_handling"].is_null());
}

TEST_CASE("a record with a held value and reversed time tags is handled, with the headline before and after",
          "[cli][quality]") {
  const auto dir = lever::test::scratch_dir("quality-handled");
  // A repeated row and a pair of swapped tags: the reader keeps them, the checks leave them out.
  std::string text = lever::test::slurp(gem8_record());
  const std::string row = "26.995,-2.8261,0.5559\n";
  text.replace(text.find(row), row.size(), row + row);
  const auto path = dir / "repeated.csv";
  std::ofstream(path) << text;
  const auto r = lever::test::run_tool("lever-fit", path.string() + " --rocket gem8 --json");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(r.out);
  CHECK(has_finding(j, "duplicate_time"));
  REQUIRE(j["data_quality_handling"].is_object());
  CHECK(j["data_quality_handling"]["excluded"] == 2);
  CHECK(j["data_quality_handling"]["after"]["total_rate_mrad_s"].is_number());
  const auto t = lever::test::run_tool("lever-fit", path.string() + " --rocket gem8");
  CHECK(t.out.find("Data quality") != std::string::npos);
  CHECK(t.out.find("with them") != std::string::npos);
  // diagnose: the same findings, before and after as its model-averaged headline, the verdict says so.
  const auto d = lever::test::run_tool("lever-fit", "diagnose " + path.string() + " --rocket gem8 --json");
  INFO(d.err);
  REQUIRE(d.exit_code == 0);
  const auto dj = nlohmann::json::parse(d.out);
  CHECK(dj["data_quality"] == j["data_quality"]);
  REQUIRE(dj["data_quality_handling"].is_object());
  CHECK(dj["data_quality_handling"]["before"]["total_rate_mrad_s"].is_number());
  CHECK(dj["data_quality_handling"]["after"]["total_rate_mrad_s"].is_number());
  const auto dt = lever::test::run_tool("lever-fit", "diagnose " + path.string() + " --rocket gem8");
  CHECK(dt.out.find("after the data-quality handling: 2 samples excluded") != std::string::npos);
}
