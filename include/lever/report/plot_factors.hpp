#pragma once
// The figure of `lever-fit pool --plot` (docs/pool.md §1): each flight's own estimate of each
// shared factor with its 1-sigma bar against the flight's index, the pooled value as a line
// with its +-1 sigma band, the flights the homogeneity test names in another colour. The
// pool layer fills the plain data below (pool_report.hpp, write_pool_plot); the figure is
// drawn in the one PlotSession in the style of the fit and diagnose figures.

#include <filesystem>
#include <string>
#include <vector>

namespace lever {

/// One shared factor: its pooled value and every flight's own estimate (flight order).
struct FactorEstimates {
  std::string name;  ///< e.g. "joint_stiffness"
  double pooled = 1.0, pooled_sigma = 0.0;
  std::vector<double> own, own_sigma;
};

struct FactorFigure {
  std::string title;
  std::vector<std::string> lines;  ///< under the title
  std::vector<FactorEstimates> factors;
  std::vector<bool> odd;           ///< per flight: named by the homogeneity test
};

/// Draw the figure to FILE.png or FILE.svg, one panel per factor. Throws std::invalid_argument
/// (format) or std::runtime_error (cannot write, no PLplot).
void write_factor_plot(const std::filesystem::path& path, const FactorFigure& figure);

}  // namespace lever
