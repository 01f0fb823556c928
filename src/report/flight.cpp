// One flight in, one Report out (flight.hpp).
#include "lever/report/flight.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <utility>

#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

namespace {

void check_positive(const std::optional<double>& value, const char* what, const char* unit) {
  if (value && !(std::isfinite(*value) && *value > 0.0)) {
    throw ModelError(fmt::format("{} must be a positive number of {} (got {})", what, unit, *value));
  }
}

void check_options(const FlightOptions& options) {
  check_positive(options.t_max_ms, "the fit window t_max_ms", "ms");
  check_positive(options.validate_after_ms, "the validation time validate_after_ms", "ms");
  check_positive(options.fit.pitch_noise_mrad, "the pitch noise", "mrad");
  check_positive(options.fit.yaw_noise_mrad, "the yaw noise", "mrad");
  if (const std::string_view problem = goal_spec_problem({options.goal.goal_mrad_s.value_or(kMallaunchGoal_mrad_s), options.goal.confidence});
      !problem.empty())
    throw ModelError(std::string(problem));
  if (options.method == Method::kGraphical && options.fit.loss.kind != LossKind::kSquared) {
    throw ModelError("a robust loss applies to the least-squares method only, not to the graphical method");
  }
}

/// Fewer samples than free parameters is a bad input file, not a failed fit: name what the
/// data cannot determine (the fit's own diagnosis when it has one).
void check_sample_count(const TwoBodyModel& model, const FitSamples& samples, const LeverRecord& record,
                        const FlightOptions& options) {
  int n_free = 0;
  for (const auto& f : options.fit.fixed) n_free += f ? 0 : 1;
  if (static_cast<int>(samples.size()) >= n_free) return;
  std::string detail;
  try {
    (void)fit(model, samples, options.fit);
  } catch (const FitError& e) {
    detail = e.what();
  }
  if (detail.empty()) detail = fmt::format("not identifiable: {} samples for {} free parameters", samples.size(), n_free);
  if (options.t_max_ms) detail += fmt::format(" (samples with t - t_eog <= {} ms)", *options.t_max_ms);
  if (options.validate_after_ms) detail += fmt::format(" (samples before the validation time {} ms)", *options.validate_after_ms);
  throw InputError(record.source, 0, 0, detail);
}

/// The samples before `after_ms` (returned) and after it (`held_out`); a time that leaves
/// either side empty is a request that makes no sense for this record (ModelError, exit 2).
FitSamples validation_split(const FitSamples& samples, const LeverRecord& record, double after_ms,
                            FitSamples& held_out) {
  FitSamples fitted;
  split_samples(samples, after_ms, fitted, held_out);
  if (fitted.size() == 0 || held_out.size() == 0) {
    double first_ms = INFINITY, last_ms = -INFINITY;
    for (const ChannelSamples* ch : {&samples.pitch, &samples.yaw})
      if (ch->size() > 0) {
        first_ms = std::min(first_ms, ch->t_s.front() * 1000.0);
        last_ms = std::max(last_ms, ch->t_s.back() * 1000.0);
      }
    throw ModelError(fmt::format("{}: validation after {} ms: no sample {} it (the samples span {} .. {} ms after EOG)",
                                 record.source, after_ms, fitted.size() == 0 ? "before" : "at or after", first_ms,
                                 last_ms));
  }
  return fitted;
}

ReportContext context_of(const LeverRecord& record, std::string rocket_source, const FlightOptions& options) {
  ReportContext ctx;
  ctx.input_path = record.source;
  ctx.flight = record.flight;
  ctx.rocket_source = std::move(rocket_source);
  ctx.t_eog_ms = record.t_eog_ms;
  ctx.t_max_ms = options.t_max_ms;
  ctx.dropped_before_eog = record.dropped_before_eog;
  ctx.unknown_metadata = record.unknown_keys;
  ctx.method = options.method;
  ctx.loss = options.fit.loss;
  ctx.fixed = options.fit.fixed;
  ctx.pitch_noise_mrad = options.fit.pitch_noise_mrad;
  ctx.yaw_noise_mrad = options.fit.yaw_noise_mrad;
  return ctx;
}

}  // namespace

std::shared_ptr<const TwoBodyModel> flight_model(const Rocket& rocket, const std::string& rocket_source) {
  try {
    return shared_two_body_model(rocket);
  } catch (const ModelError& e) {
    throw InputError(rocket_source, 0, 0, e.what());
  }
}

Report fit_flight(const LeverRecord& record, const Rocket& rocket, std::string rocket_source,
                  const FlightOptions& options) {
  check_options(options);
  std::shared_ptr<const TwoBodyModel> model = flight_model(rocket, rocket_source);
  return fit_flight(record, std::move(model), std::move(rocket_source), options);
}

namespace {

/// The fit of the record as it is (no data-quality handling).
Report fit_as_given(const LeverRecord& record, std::shared_ptr<const TwoBodyModel> model, std::string rocket_source,
                    const FlightOptions& options) {
  FitSamples samples = select_samples(record, options.t_max_ms);
  FitSamples held_out;
  if (options.validate_after_ms) samples = validation_split(samples, record, *options.validate_after_ms, held_out);
  check_sample_count(*model, samples, record, options);

  GraphicalOptions graphical_options = options.graphical;
  graphical_options.fixed = options.fit.fixed;
  std::optional<FitResult> least_squares;
  std::optional<GraphicalResult> graphical_result;
  try {
    if (options.method != Method::kGraphical) least_squares = fit(*model, samples, options.fit);
    if (options.method != Method::kLeastSquares) graphical_result = graphical(*model, samples, graphical_options);
  } catch (const FitError& e) {
    throw FitError(fmt::format("{}: fit failed: {}", record.source, e.what()));
  }
  ReportContext context = context_of(record, std::move(rocket_source), options);
  context.goal = goal_spec(options.goal, model->rocket());
  Report report = make_report(std::move(context), model, std::move(samples),
                              std::move(least_squares), std::move(graphical_result));
  if (options.validate_after_ms) {
    const double pitch_noise = report.least_squares ? report.least_squares->pitch.noise_mrad : report.graphical->noise_mrad;
    const double yaw_noise = report.least_squares ? report.least_squares->yaw.noise_mrad : report.graphical->noise_mrad;
    report.validation = validate_prediction(*model, report.value(), report.covariance(), pitch_noise, yaw_noise,
                                            held_out, *options.validate_after_ms);
  }
  if (report.least_squares) {
    // Refits only for the factors with a tolerance: a rocket without any costs nothing here.
    report.rocket_uncertainty = propagate_tolerances(*model, report.samples, options.fit, *report.least_squares,
                                                     *report.least_squares_mallaunch);
    for (const auto& w : report.rocket_uncertainty->warnings) report.warnings.push_back(w);
  }
  return report;
}

}  // namespace

Report fit_flight(const LeverRecord& record, std::shared_ptr<const TwoBodyModel> model, std::string rocket_source,
                  const FlightOptions& options) {
  check_options(options);
  if (!options.data_quality) return fit_as_given(record, std::move(model), std::move(rocket_source), options);
  const RecordQuality quality = check_record(record, options.quality);
  const LeverRecord& used = quality.excluded > 0 ? quality.handled : record;
  std::optional<Report> fitted;
  try {
    fitted.emplace(fit_as_given(used, model, rocket_source, options));
  } catch (const InputError& e) {
    if (quality.excluded == 0) throw;
    // Too few samples after the handling: say what the handling took away.
    throw InputError(e.file(), e.line(), e.column(),
                     fmt::format("{}; the data-quality handling left out {} samples: {} {}: {}", e.problem(),
                                 quality.excluded, quality.findings.front().channel,
                                 to_string(quality.findings.front().kind), quality.findings.front().detail));
  }
  Report report = std::move(*fitted);
  DataQuality& dq = report.data_quality;
  dq.findings = quality.findings;
  dq.excluded = quality.excluded;
  // The noise-level criterion judges the data's own scatter (all six parameters free), never a
  // given noise figure: the same numbers as under diagnose.
  for (QualityFinding& f : fit_plausibility(*model, report.samples, 0.0, 0.0, options.quality, options.plausibility))
    dq.findings.push_back(std::move(f));
  if (dq.handled()) {
    dq.after = report.mallaunch().total.total;
    FlightOptions plain = options;
    plain.data_quality = false;
    try {
      dq.before = fit_as_given(record_as_given(record), model, rocket_source, plain).mallaunch().total.total;
    } catch (const std::exception& e) {
      dq.before_note = e.what();
    }
  }
  for (const QualityFinding& f : dq.findings) report.warnings.push_back(quality_warning(f));
  if (dq.handled() && dq.before && dq.after) {
    report.warnings.push_back(fmt::format(
        "data quality: {} sample(s) excluded by the handling; the total rate at EOG is {:.2f} +- {:.2f} mrad/s with "
        "them and {:.2f} +- {:.2f} mrad/s without",
        dq.excluded, dq.before->magnitude_mrad_s, dq.before->sigma_mrad_s, dq.after->magnitude_mrad_s,
        dq.after->sigma_mrad_s));
  }
  return report;
}

FlightInput read_flight(const std::filesystem::path& csv_path, const std::string& rocket, const ReadOptions& options) {
  FlightInput in{read_lever_csv(csv_path, options), Rocket{}, std::string()};
  in.rocket = rocket_for_record(rocket, in.record.rocket_ref, csv_path, &in.rocket_source);
  return in;
}

Report fit_flight_file(const std::filesystem::path& csv_path, const std::string& rocket, const FlightOptions& options) {
  FlightInput in = read_flight(csv_path, rocket, options.read);
  return fit_flight(in.record, in.rocket, std::move(in.rocket_source), options);
}

}  // namespace lever
