#pragma once
// Test-report figure of a fit (PLplot, cairo drivers): pitch and yaw nose angles against time
// after EOG, measured points and model curves (least squares solid, graphical dashed), with
// residual panels underneath showing the +-1 sigma noise band, and under those each channel's
// residual autocorrelation with the 95% band of a white sequence (ChannelFit::acf, acf_band).

#include <filesystem>

#include "lever/report/plot_session.hpp"
#include "lever/report/report.hpp"

namespace lever {

struct PlotOptions {
  int width_px = 1600;   ///< PNG size; SVG uses the same aspect
  int height_px = 1000;
};

/// Write the figure; the format follows the extension, any case: .png (pngcairo) or .svg
/// (svgcairo). Drawn in a PlotSession: written next to its final name, renamed when complete. Throws
/// std::invalid_argument for an unsupported extension and std::runtime_error when the file
/// cannot be written or the driver is missing.
void write_plot(const std::filesystem::path& path, const Report& report, const PlotOptions& options = {});

}  // namespace lever
