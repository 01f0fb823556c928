#pragma once
// The distribution of vibration-induced mallaunch rates of many flights against the goal
// (lever-fit batch and merge --summary-plot; docs/batch.md, "Outputs").

#include <filesystem>
#include <string>
#include <vector>

namespace lever {

/// Bins of the histogram: `width` wide from 0 to bins * width, one edge on the goal.
struct RateHistogram {
  double width = 0.0;
  std::vector<double> counts;
};

/// About 2 sqrt(n) bins (12..60) over 0 .. max(1.6 goal, 1.08 max rate), one edge on the goal.
RateHistogram rate_histogram(const std::vector<double>& sorted_rates_mrad_s, double goal_mrad_s);

/// Draw the histogram to FILE.png or FILE.svg (one PLplot session, report/plot_session.hpp):
/// bars beyond the goal in red; median, 90th percentile, maximum and the share above the goal
/// in the header. Throws std::invalid_argument (format) or std::runtime_error (cannot write).
void write_mallaunch_histogram(const std::filesystem::path& file, const std::vector<double>& rates_mrad_s,
                               const std::string& title);

}  // namespace lever
