#pragma once
// summary.csv: one row per flight (docs/batch.md, "Outputs"). A row is printed from typed
// fields; the fields come from a fresh Report (process_flight) or, for a result line stored
// on disk by an earlier run, from that line's JSON. Both must give the same row (a test).

#include <array>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/goal.hpp"

namespace lever {

struct Report;

/// The cells of one summary.csv row; an empty optional is an empty cell.
struct SummaryFields {
  std::string path, flight, status, hash, rocket;  ///< hash "" when the file was unreadable
  std::optional<std::size_t> pitch_samples, yaw_samples;
  std::array<std::optional<double>, kNumParams> value{}, sigma{};  ///< display units
  std::optional<double> mallaunch_rate_mrad_s, mallaunch_rate_sigma_mrad_s;
  /// The total transverse rate at EOG (every source; diagnose's model average under --diagnose).
  std::optional<double> total_rate_mrad_s, total_rate_sigma_mrad_s;
  std::optional<bool> determined;  ///< diagnose only: do the credible models agree
  /// The goal decision (diagnose's under --diagnose): the goal, P(total > goal), the decision.
  std::optional<double> goal_mrad_s, p_exceeds;
  std::string goal_decision;  ///< "meets", "exceeds", "undecided"; "" for a failed flight
  std::optional<double> misalignment_rate_mrad_s;
  std::optional<double> pitch_rms_mrad, yaw_rms_mrad, whiteness_p;
  std::string sigma_basis;
  std::optional<std::size_t> warnings;               ///< their number
  std::optional<std::size_t> data_quality;           ///< the number of data-quality findings
  std::optional<std::vector<std::string>> effects;   ///< nullopt: not diagnosed
  std::string error;
};

/// Columns of summary.csv (without newline).
std::string summary_header();

/// The row (without newline): numbers in the shortest form that reads back exactly.
std::string summary_row(const SummaryFields& fields);

/// The report's cells (input counts, estimates, mallaunch, residuals, warnings), as its
/// JSON (to_json) carries them: non-finite numbers are empty cells.
void add_report_fields(SummaryFields& fields, const Report& report);

/// The goal cells of a decision (the report's, or diagnose's headline under --diagnose).
void set_goal_fields(SummaryFields& fields, const GoalAssessment& goal);

/// The fields of a stored results.jsonl object (missing or null members: empty cells).
SummaryFields summary_fields(const nlohmann::ordered_json& result);

}  // namespace lever
