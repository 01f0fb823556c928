#pragma once
// The lever-fit report: terminal table, JSON ("lever-fit/1", docs/json-schema.md) and the
// residual CSV. Everything is built in memory so that a tool prints nothing on failure.

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

/// Vibration-induced mallaunch rate and the misalignment's contribution to the mean rate.
struct Mallaunch {
  double c_factor = 0.0;              ///< exact C of the model (TwoBodyModel::c_factor)
  double c_factor_paper = 0.0;        ///< the paper's printed formula, for comparison
  double rate_pitch_mrad_s = 0.0;     ///< omega'_20 = C dTheta_n0
  double rate_yaw_mrad_s = 0.0;       ///< omega'_30 = C dPsi_n0
  double sigma_pitch_mrad_s = 0.0;
  double sigma_yaw_mrad_s = 0.0;
  double magnitude_mrad_s = 0.0;      ///< |omega'|
  double sigma_mrad_s = 0.0;          ///< propagated through the covariance (first order)
  double goal_mrad_s = 10.0;          ///< the paper's stated goal for free-flight rockets
  /// Mean transverse rate of the nose caused by the misalignment alone (drift of the mean
  /// axis per the closed-form model), components and magnitude with its sigma.
  double misalignment_pitch_mrad_s = 0.0;
  double misalignment_yaw_mrad_s = 0.0;
  double misalignment_mrad_s = 0.0;
  double misalignment_sigma_mrad_s = 0.0;
};

/// omega' = C (dTheta_n0, dPsi_n0) with uncertainty from `covariance` (display units).
Mallaunch mallaunch(const TwoBodyModel& model, const Params& value, const Matrix6& covariance);

/// The misalignment's mean-rate map: d(mean nose rate)/d(alpha) as a 2x2 matrix
/// [pitch; yaw] x [alpha_y, alpha_z] (mrad/s per mrad), from the slope of the influence
/// functions' mean line over 0..span_s.
Eigen::Matrix2d misalignment_rate_map(const TwoBodyModel& model, double span_s = 0.2);

enum class Method { kLeastSquares, kGraphical, kBoth };
std::string_view to_string(Method method);

/// Everything the report shows besides the fit itself.
struct ReportContext {
  std::string input_path;
  std::string flight;
  std::string rocket_source;  ///< preset name or path as given
  double t_eog_ms = 0.0;
  std::optional<double> t_max_ms;
  int dropped_before_eog = 0;
  std::vector<std::string> unknown_metadata;
  Method method = Method::kLeastSquares;
  LossSpec loss{};
  std::array<std::optional<double>, kNumParams> fixed{};
  std::optional<double> pitch_noise_mrad, yaw_noise_mrad;
};

struct Report {
  ReportContext context;
  const TwoBodyModel* model = nullptr;
  FitSamples samples;
  std::optional<FitResult> least_squares;
  std::optional<GraphicalResult> graphical;
  std::vector<std::string> warnings;  ///< all warnings (input, fit, graphical)

  /// The primary estimate (least squares when present, else graphical).
  const Params& value() const;
  const Params& sigma() const;
  const Matrix6& covariance() const;
};

/// Assemble a report: runs nothing, collects the warnings of the parts.
Report make_report(const ReportContext& context, const TwoBodyModel& model, FitSamples samples,
                   std::optional<FitResult> least_squares, std::optional<GraphicalResult> graphical);

/// Human-readable table (fmt), ends with a newline.
std::string format_table(const Report& report);

/// Machine-readable report, schema "lever-fit/1" (docs/json-schema.md).
nlohmann::ordered_json to_json(const Report& report);

/// Residual CSV: `time_ms,pitch_residual_mrad,yaw_residual_mrad` (data minus model of the
/// primary estimate) on the union of the sample instants, empty cells where a channel has no
/// sample; '#' metadata lines first.
std::string residuals_csv(const Report& report);

}  // namespace lever
