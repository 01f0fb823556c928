#pragma once
// The typed API under every front end (the lever-fit command, batch, diagnose, Python): one
// flight in, one Report out. The views (format_table, to_json, residuals_csv, write_plot,
// batch's summary row) only print the Report; none of them computes physics.
// Data path and layers: docs/architecture.md.

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/estimation/plausibility.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/io/quality.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/report.hpp"

namespace lever {

/// Everything a front end may set for one flight.
struct FlightOptions {
  /// Least-squares options. `fit.fixed` holds parameters for both methods (it replaces
  /// `graphical.fixed`), so the two estimates of --method both answer the same question.
  FitOptions fit;
  GraphicalOptions graphical;
  Method method = Method::kLeastSquares;
  /// Fit window: samples with t - t_eog <= t_max_ms (whole record when empty).
  std::optional<double> t_max_ms;
  /// The held-out prediction check (estimation/validation.hpp): fit to the samples with
  /// t - t_eog < validate_after_ms (within the window), predict the others (Report::validation).
  std::optional<double> validate_after_ms;
  /// How the CSV is read (used by read_flight / fit_flight_file; a given record is taken as is).
  /// Front ends set read.keep_unordered_times: the data-quality checks handle such tags.
  ReadOptions read;
  /// The goal (--goal-mrad-s; else the rocket file's [goal], else 10 mrad/s) and the confidence
  /// of its decision (--confidence), goal_spec (estimation/goal.hpp).
  GoalRequest goal;
  /// The data-quality checks and their handling before the fit (docs/quality.md); off: the
  /// record is fitted as given (the "before" headline of a handled record).
  bool data_quality = true;
  QualityLimits quality{};
  PlausibilityLimits plausibility{};
};

/// Fit one flight: the data-quality checks and their handling (check_record; docs/quality.md) ->
/// select_samples -> the pre-fit sample check -> least squares and/or the
/// graphical method -> the mallaunch physics (once) -> warnings. `rocket_source` names the
/// rocket in messages and in the report (a preset name or a path as given).
///
/// Throws
///  - ModelError for options that make no sense (t_max_ms or a channel noise not a positive
///    number, a robust loss with the graphical method only, a validate_after_ms that is not a
///    positive number or leaves no sample on one side of it: "SOURCE: ...");
///  - InputError(rocket_source) when the rocket gives no two-body model, and
///    InputError(record.source) when the record has fewer samples (in the window) than free
///    parameters: a bad input file rather than a failed fit;
/// After the fit: fit_plausibility (noise level, an inverted channel, the spin) and, when the
/// handling left samples out, the record as given fitted again for the headline before it.
/// Every finding is also a warning.
///  - FitError "SOURCE: fit failed: WHY" when a fit fails or is not identifiable.
Report fit_flight(const LeverRecord& record, const Rocket& rocket, std::string rocket_source,
                  const FlightOptions& options);

/// The same with the rocket's model already built (flight_model): a batch of many flights of
/// one rocket builds it once. Throws as above, except for the model.
Report fit_flight(const LeverRecord& record, std::shared_ptr<const TwoBodyModel> model, std::string rocket_source,
                  const FlightOptions& options);

/// The rocket's two-body model, as fit_flight builds it: InputError(rocket_source) when the
/// rocket gives none. The last few models are kept process-wide by rocket_fingerprint, so a
/// rocket seen again (every flight of an archive) shares the model already built.
std::shared_ptr<const TwoBodyModel> flight_model(const Rocket& rocket, const std::string& rocket_source);

/// A record with its rocket, as the front ends read them.
struct FlightInput {
  LeverRecord record;
  Rocket rocket;
  std::string rocket_source;
};

/// Read the CSV (options.read) and resolve its rocket with rocket_for_record (io/rocket_file.hpp):
/// `rocket` (a preset or a path, as a user gave it) when not empty, else the record's
/// `# rocket:` line. Throws InputError naming the file.
FlightInput read_flight(const std::filesystem::path& csv_path, const std::string& rocket, const ReadOptions& options);

/// read_flight then fit_flight.
Report fit_flight_file(const std::filesystem::path& csv_path, const std::string& rocket, const FlightOptions& options);

}  // namespace lever
