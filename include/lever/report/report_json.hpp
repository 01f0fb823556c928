#pragma once
// The JSON text of a report as `lever-fit --json` prints it, written directly.

#include <string>

#include "lever/report/report.hpp"

namespace lever {

/// Byte for byte to_json(report).dump(2) + "\n" (with "description" appended to the "rocket"
/// object when given), written in one pass without the nlohmann tree. Throws what dump()
/// throws (nlohmann::json::type_error) for a string that is not UTF-8.
std::string json_text(const Report& report, const std::string* rocket_description = nullptr);

/// Byte for byte to_json(report).dump(-1, ' ', false, error_handler_t::replace), the one-line
/// form of a batch result line (docs/batch.md), written directly like json_text. A string
/// that is not UTF-8 is replaced (U+FFFD) as dump() replaces it, so this never throws for it.
std::string json_line(const Report& report);

/// json_line(report) appended to `out` (a batch line is built in one string).
void append_json_line(std::string& out, const Report& report);

/// What every "mallaunch" object carries, the fit's (lever-fit/3) and diagnose's
/// (lever-fit-diagnose/3): C, the vibration-induced rate, the total and its components, the
/// sources, and the goal decision (docs/json-schema.md).
struct MallaunchCore {
  double c_factor = 0.0;
  const RateVector& vibration;
  const RateVector& total;
  const std::vector<RateSource>& sources;
  const GoalAssessment& goal;
};

/// The "goal" object of a mallaunch block (mrad_s, p_exceeds, decision, confidence,
/// total_rate_interval_mrad_s), as the JSON writes it (Python's `goal`).
nlohmann::ordered_json goal_json(const GoalAssessment& goal);

/// Those members as an object, written by the same code as the fit's (diagnose adds its own
/// members after them).
nlohmann::ordered_json mallaunch_core_json(const MallaunchCore& core);

}  // namespace lever
