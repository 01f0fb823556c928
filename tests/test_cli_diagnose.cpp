// The lever-fit diagnose command as a user runs it: the detection limits reach the text report
// and the JSON (issue 10 item 4), and the --plot name check is the one of every --plot flag.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <string>

#include <nlohmann/json.hpp>

#include "support/run_command.hpp"

namespace {
std::string gem8_record() { return std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv"; }
}  // namespace

TEST_CASE("diagnose reports what the record could not have seen, for every effect it did not name", "[cli][diagnose]") {
  const lever::test::CommandResult r = lever::test::run_tool("lever-fit", "diagnose " + gem8_record() + " --json");
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const auto j = nlohmann::json::parse(r.out);
  REQUIRE(j.contains("detection_limits"));
  const auto& limits = j["detection_limits"];
  const auto& found = j["effects_found"];
  CHECK(limits.size() >= 4);
  for (const auto& [name, limit] : limits.items()) {
    CAPTURE(name);
    // A limit is for an effect the selection did not name; a named one has an estimate instead.
    CHECK(std::find(found.begin(), found.end(), name) == found.end());
    CHECK(limit.contains("parameter"));
    CHECK(limit.contains("unit"));
    CHECK((limit["value"].is_number() || limit["value"].is_null()));
    if (limit["value"].is_number()) CHECK(limit["value"].get<double>() > 0.0);
  }
  // GEM 8's shipped record sees a joint-stiffness error of about a percent (docs/plan.md).
  if (std::find(found.begin(), found.end(), "joint_stiffness") == found.end()) {
    REQUIRE(limits.contains("joint_stiffness"));
    const double v = limits["joint_stiffness"]["value"].get<double>();
    CHECK(v > 0.0);
    CHECK(std::isfinite(v));
  }
  const lever::test::CommandResult text = lever::test::run_tool("lever-fit", "diagnose " + gem8_record());
  REQUIRE(text.exit_code == 0);
  CHECK(text.out.find("would not have been seen") != std::string::npos);
}

TEST_CASE("diagnose accepts a plot name in any case, like lever-fit --plot", "[cli][diagnose]") {
  const auto dir = lever::test::scratch_dir("diagnose-plot");
  const lever::test::CommandResult r =
      lever::test::run_tool("lever-fit", "diagnose " + gem8_record() + " --plot " + (dir / "D.PNG").string());
  INFO(r.err);
  CHECK(r.exit_code == 0);
  CHECK(std::filesystem::exists(dir / "D.PNG"));
  const lever::test::CommandResult bad =
      lever::test::run_tool("lever-fit", "diagnose " + gem8_record() + " --plot " + (dir / "d.jpg").string());
  CHECK(bad.exit_code == 2);
}
