// The residual CSV of a report (residuals_csv, report.hpp).
#include <iterator>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "lever/report/report.hpp"
#include "report_residuals.hpp"

namespace lever {

std::string residuals_csv(const Report& report) {
  const FitSamples& s = report.samples;
  std::vector<double> rp, ry;
  if (report.least_squares) {
    rp = report.least_squares->pitch.residual_mrad;
    ry = report.least_squares->yaw.residual_mrad;
  } else {
    detail::residuals_of(*report.model, s, report.graphical->value, rp, ry);
  }
  // Union of instants on the file's clock; both channels are in increasing time order.
  std::map<double, std::pair<std::optional<double>, std::optional<double>>> rows;
  for (std::size_t i = 0; i < s.pitch.size(); ++i) rows[s.pitch.time_ms[i]].first = rp[i];
  for (std::size_t i = 0; i < s.yaw.size(); ++i) rows[s.yaw.time_ms[i]].second = ry[i];
  std::string out;
  auto it = std::back_inserter(out);
  fmt::format_to(it, "# lever-fit residuals: data minus model ({})\n",
                 report.least_squares ? "least squares" : "graphical method");
  fmt::format_to(it, "# input: {}\n", report.context.input_path);
  fmt::format_to(it, "# t_eog_ms: {}\n", s.t_eog_ms);
  out += "time_ms,pitch_residual_mrad,yaw_residual_mrad\n";
  for (const auto& [t, v] : rows) {
    fmt::format_to(it, "{:.6f},{},{}\n", t, v.first ? fmt::format("{:.6f}", *v.first) : std::string(),
                   v.second ? fmt::format("{:.6f}", *v.second) : std::string());
  }
  return out;
}

}  // namespace lever
