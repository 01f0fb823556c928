#pragma once
// The lever-fit report: terminal table, JSON ("lever-fit/3", docs/json-schema.md) and the
// residual CSV. Everything is built in memory so that a tool prints nothing on failure.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/estimation/plausibility.hpp"
#include "lever/estimation/tolerance.hpp"
#include "lever/estimation/validation.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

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
  /// The goal the total rate is decided against and the confidence (--goal-mrad-s, the rocket
  /// file's goal_mrad_s, --confidence).
  GoalSpec goal;
};

/// The result of one flight: everything any view prints (table, JSON, residual CSV, plot,
/// batch row). Owns its model, so it can be returned and kept (fit_flight, report/flight.hpp).
struct Report {
  ReportContext context;
  std::shared_ptr<const TwoBodyModel> model;
  FitSamples samples;
  std::optional<FitResult> least_squares;
  std::optional<GraphicalResult> graphical;
  /// The mallaunch physics of each estimate, computed once by make_report.
  std::optional<Mallaunch> least_squares_mallaunch;
  std::optional<Mallaunch> graphical_mallaunch;
  /// The rocket's tolerances propagated into the least-squares estimate (fit_flight; empty
  /// for the graphical method alone): sigma(data), sigma(rocket), combined, the dominant factor.
  std::optional<RocketUncertainty> rocket_uncertainty;
  /// The held-out prediction check (fit_flight with validate_after_ms): the estimate above is
  /// fitted to the samples before it, `samples` are those, and this predicts the rest.
  std::optional<Validation> validation;
  std::vector<std::string> warnings;  ///< all warnings (input, fit, graphical, goal, data quality)
  /// The data-quality findings of the record (fit_flight; docs/quality.md) and the headline before
  /// and after their handling.
  DataQuality data_quality;

  /// The primary estimate (least squares when present, else graphical).
  const Params& value() const;
  const Params& sigma() const;
  const Matrix6& covariance() const;
  const Mallaunch& mallaunch() const;
};

/// Assemble a report: computes the mallaunch rate of each estimate and collects the
/// warnings of the parts. At least one estimate must be given.
Report make_report(const ReportContext& context, std::shared_ptr<const TwoBodyModel> model, FitSamples samples,
                   std::optional<FitResult> least_squares, std::optional<GraphicalResult> graphical);

/// Same with a copy of `model` (tests that keep one model for many reports).
Report make_report(const ReportContext& context, const TwoBodyModel& model, FitSamples samples,
                   std::optional<FitResult> least_squares, std::optional<GraphicalResult> graphical);

/// Human-readable table (fmt), ends with a newline.
std::string format_table(const Report& report);

/// Machine-readable report, schema "lever-fit/3" (docs/json-schema.md).
nlohmann::ordered_json to_json(const Report& report);

/// Residual CSV: `time_ms,pitch_residual_mrad,yaw_residual_mrad` (data minus model of the
/// primary estimate) on the union of the sample instants, empty cells where a channel has no
/// sample; '#' metadata lines first.
std::string residuals_csv(const Report& report);

}  // namespace lever
