#pragma once
// What a batch run prints about its failed flights: each distinct error once, with the count
// of flights that failed that way, in path order. results.jsonl and summary.csv keep every
// flight's own error; this is only the printed report.

#include <cstddef>
#include <string>
#include <vector>

namespace lever {

/// One failed flight: its path and its one-line error (which usually starts with the path).
struct FlightFailure {
  std::size_t index = 0;  ///< in the run's path order
  std::string path;
  std::string message;
};

/// The error with the flight's own path taken off its front ("a/f1.csv: X" and
/// "b/f2.csv: X" fail the same way), or the whole error when it names another file.
std::string failure_reason(const FlightFailure& failure);

/// The report's lines (without the program prefix): per distinct reason, in the order of its
/// first flight, that flight's error when it is the only one, else "N flights failed the same
/// way, e.g. ERROR"; after `max_lines` of them, one line saying how many more reasons there
/// are and that `summary_path` lists every flight's error.
std::vector<std::string> failure_report_lines(std::vector<FlightFailure> failures, std::size_t max_lines,
                                              const std::string& summary_path);

}  // namespace lever
