// The JSON of a report, schema "lever-fit/3" (docs/json-schema.md), written once: each part of
// the schema is one function template over a writer (json_writer.hpp), and both outputs come
// from the same templates:
//   to_json                  JsonTree, the nlohmann tree (Python's as_dict)
//   json_text, json_line     JsonText, the bytes of that tree's dump(2) / dump(-1) written
//                            directly (building the tree cost ~60 us a flight, docs/performance.md)
// A new field is one line here. A string that is not valid UTF-8 makes JsonText give up and
// the tree be dumped instead, so that dump()'s type_error (json_text) or its U+FFFD
// replacement (json_line) stays nlohmann's. tests/test_report.cpp compares the two writers.
#include "lever/report/report_json.hpp"

#include <algorithm>
#include <optional>
#include <string_view>
#include <vector>

#include "json_writer.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/report.hpp"
#include "report_residuals.hpp"

namespace lever {

namespace {
using json = nlohmann::ordered_json;
using detail::JsonText;
using detail::JsonTree;
using detail::NotUtf8;

/// The report's parameter keys ("theta_n0_mrad", ...), built once: every report writes them.
const std::array<std::string, kNumParams>& json_keys() {
  static const std::array<std::string, kNumParams> keys = [] {
    std::array<std::string, kNumParams> k;
    for (std::size_t j = 0; j < k.size(); ++j) {
      std::string unit = param_units()[j];
      std::replace(unit.begin(), unit.end(), '/', '_');
      k[j] = param_names()[j] + "_" + unit;
    }
    return k;
  }();
  return keys;
}

/// One estimate's parameter table (the "estimates" object).
struct EstimateTable {
  const Params& value;
  const Params& sigma;
  const std::array<bool, kNumParams>& fixed;
  double interval_factor;                   ///< ci95 = value +- interval_factor sigma
  const Params* sigma_white = nullptr;      ///< least squares only
  const Params* sigma_coloured = nullptr;   ///< least squares only
};

EstimateTable table_of(const FitResult& f) {
  return {f.value, f.sigma, f.fixed, f.interval_factor, &f.sigma_white, &f.sigma_coloured};
}

/// The graphical method's sigmas come from the readings' noise: a normal interval.
EstimateTable table_of(const GraphicalResult& g) { return {g.value, g.sigma, g.fixed, stats::kNormal95}; }

/// What the JSON shows of the graphical estimate beyond the result itself, computed once per
/// report (the primary block and the "graphical" block both show it).
struct GraphicalExtras {
  Matrix6 correlation;
  double pitch_rms_mrad = 0.0;
  double yaw_rms_mrad = 0.0;
};

GraphicalExtras graphical_extras(const Report& report) {
  const GraphicalResult& g = *report.graphical;
  std::vector<double> rp, ry;
  detail::residuals_of(*report.model, report.samples, g.value, rp, ry);
  return {stats::correlation(g.covariance, stats::CorrelationRounding::kJointRoot), stats::rms(rp), stats::rms(ry)};
}

// ---------------------------------------------------------------------------------------
// The schema, one template per part.

template <class W>
void write_value_sigma(W& w, double value, double sigma) {
  w.begin_object();
  w.key("value").number(value);
  w.key("sigma").number(sigma);
  w.end_object();
}

template <class W>
void write_estimates(W& w, const EstimateTable& e) {
  w.begin_object();
  for (int j = 0; j < kNumParams; ++j) {
    const auto js = static_cast<std::size_t>(j);
    w.key(json_keys()[js]).begin_object();
    w.key("value").number(e.value(j));
    w.key("sigma").number(e.sigma(j));
    w.key("unit").string(param_units()[js]);
    w.key("fixed").boolean(e.fixed[js]);
    w.key("ci95").begin_array();
    w.number(e.value(j) - e.interval_factor * e.sigma(j));
    w.number(e.value(j) + e.interval_factor * e.sigma(j));
    w.end_array();
    if (e.sigma_white) w.key("sigma_white").number((*e.sigma_white)(j));
    if (e.sigma_coloured) w.key("sigma_coloured").number((*e.sigma_coloured)(j));
    w.end_object();
  }
  w.end_object();
}

template <class W>
void write_matrix(W& w, const Matrix6& m) {
  w.begin_array();
  for (int a = 0; a < kNumParams; ++a) {
    w.begin_array();
    for (int b = 0; b < kNumParams; ++b) w.number(m(a, b));
    w.end_array();
  }
  w.end_array();
}

template <class W>
void write_correlations(W& w, const Matrix6& corr) {
  w.begin_object();
  w.key("names").strings(param_names());
  w.key("matrix");
  write_matrix(w, corr);
  w.end_object();
}

/// The goal decision (docs/json-schema.md "goal").
template <class W>
void write_goal(W& w, const GoalAssessment& g) {
  w.begin_object();
  w.key("mrad_s").number(g.goal_mrad_s);
  w.key("p_exceeds").number(g.p_exceeds);
  w.key("decision").string(to_string(g.decision));
  w.key("confidence").number(g.confidence);
  w.key("total_rate_interval_mrad_s").begin_array();
  w.number(g.rate_low_mrad_s);
  w.number(g.rate_high_mrad_s);
  w.end_array();
  w.end_object();
}

/// The members every mallaunch block has, the fit's and diagnose's (written here once; the
/// object is left open for the caller's own members).
template <class W>
void write_mallaunch_core(W& w, const MallaunchCore& m) {
  w.key("c_factor").number(m.c_factor);
  w.key("rate_mrad_s");
  write_value_sigma(w, m.vibration.magnitude_mrad_s, m.vibration.sigma_mrad_s);
  w.key("total_rate_mrad_s");
  write_value_sigma(w, m.total.magnitude_mrad_s, m.total.sigma_mrad_s);
  w.key("total_components_mrad_s").begin_array();
  w.number(m.total.rate_mrad_s.x());
  w.number(m.total.rate_mrad_s.y());
  w.end_array();
  w.key("sources").begin_object();
  for (const RateSource& s : m.sources) {
    w.any_key(s.name).begin_object();
    w.key("rate_mrad_s").begin_array();
    w.number(s.rate.rate_mrad_s.x());
    w.number(s.rate.rate_mrad_s.y());
    w.end_array();
    w.key("sigma").number(s.rate.sigma_mrad_s);
    w.end_object();
  }
  w.end_object();
  w.key("goal");
  write_goal(w, m.goal);
}

template <class W>
void write_mallaunch(W& w, const Mallaunch& m) {
  w.begin_object();
  write_mallaunch_core(w, MallaunchCore{m.c_factor, m.total.total, m.total.total, m.total.sources, m.goal});
  w.key("precession_share").number(m.precession_share);
  w.key("c_factor_paper_formula").number(m.c_factor_paper);
  w.key("pitch_rate_mrad_s");
  write_value_sigma(w, m.rate_pitch_mrad_s, m.sigma_pitch_mrad_s);
  w.key("yaw_rate_mrad_s");
  write_value_sigma(w, m.rate_yaw_mrad_s, m.sigma_yaw_mrad_s);
  w.key("misalignment_rate_mrad_s");
  write_value_sigma(w, m.misalignment_mrad_s, m.misalignment_sigma_mrad_s);
  w.key("misalignment_pitch_rate_mrad_s").number(m.misalignment_pitch_mrad_s);
  w.key("misalignment_yaw_rate_mrad_s").number(m.misalignment_yaw_mrad_s);
  w.end_object();
}

template <class W>
void write_input(W& w, const Report& report) {
  const ReportContext& c = report.context;
  w.begin_object();
  w.key("path").string(c.input_path);
  w.key("flight").string(c.flight);
  w.key("t_eog_ms").number(c.t_eog_ms);
  w.key("t_max_ms").optional_number(c.t_max_ms);
  w.key("pitch_samples").unsigned_integer(report.samples.pitch.size());
  w.key("yaw_samples").unsigned_integer(report.samples.yaw.size());
  w.key("dropped_before_eog").integer(c.dropped_before_eog);
  w.key("unknown_metadata").strings(c.unknown_metadata);
  w.end_object();
}

template <class W>
void write_rocket(W& w, const Report& report, const std::string* description) {
  const TwoBodyModel& model = *report.model;
  const Rocket& rocket = model.rocket();
  const DerivedQuantities q = derive(rocket);
  w.begin_object();
  w.key("name").string(rocket.name);
  w.key("source").string(report.context.rocket_source);
  w.key("k1").number(q.k1);
  w.key("k2").number(q.k2);
  w.key("I_T_kg_m2").number(q.I_T_kg_m2);
  w.key("I_A_kg_m2").number(q.I_A_kg_m2);
  w.key("l_C_m").number(q.l_C_m);
  w.key("spin_rate_rad_s").number(rocket.spin_rate_rad_s);
  w.key("thrust_N").number(rocket.thrust_N);
  w.key("modes").begin_array();
  for (const Mode& m : model.modes()) {
    w.begin_object();
    w.key("kind").string(m.kind);
    w.key("body_frequency_hz").number(m.body_frequency_hz);
    w.key("inertial_frequency_hz").number(m.inertial_frequency_hz);
    w.key("damping_ratio").number(m.damping_ratio);
    w.end_object();
  }
  w.end_array();
  if (description) w.key("description").string(*description);
  w.end_object();
}

/// The primary estimate's first keys, the same for least squares and the graphical method.
template <class W>
void write_primary_estimate(W& w, const EstimateTable& e, std::string_view sigma_basis, const Matrix6& correlation,
                            const Matrix6& covariance) {
  w.key("estimates");
  write_estimates(w, e);
  w.key("sigma_basis").string(sigma_basis);
  w.key("interval_factor").number(e.interval_factor);
  w.key("correlations");
  write_correlations(w, correlation);
  w.key("covariance");
  write_matrix(w, covariance);
}

/// The first members of the primary estimate's "residuals" object.
template <class W>
void write_rms_and_noise(W& w, double pitch_rms, double yaw_rms, double pitch_noise, double yaw_noise) {
  w.key("pitch_rms_mrad").number(pitch_rms);
  w.key("yaw_rms_mrad").number(yaw_rms);
  w.key("pitch_noise_mrad").number(pitch_noise);
  w.key("yaw_noise_mrad").number(yaw_noise);
}

template <class W>
void write_channel(W& w, const ChannelFit& ch) {
  w.begin_object();
  w.key("samples").integer(ch.n);
  w.key("rms_mrad").number(ch.rms_mrad);
  w.key("noise_mrad").number(ch.noise_mrad);
  w.key("noise_source").string(to_string(ch.noise_source));
  w.key("ljung_box_q").number(ch.ljung_box_q);
  w.key("ljung_box_lags").integer(ch.ljung_box_lags);
  w.key("coloured_lags").integer(ch.coloured_lags);
  w.key("acf").numbers(ch.acf);
  w.key("acf_band").number(ch.acf_band);
  w.end_object();
}

template <class W>
void write_least_squares_residuals(W& w, const FitResult& f) {
  w.begin_object();
  write_rms_and_noise(w, f.pitch.rms_mrad, f.yaw.rms_mrad, f.pitch.noise_mrad, f.yaw.noise_mrad);
  w.key("chi2").number(f.chi2);
  w.key("dof").integer(f.dof);
  w.key("variance_factor").number(f.variance_factor);
  w.key("ljung_box").begin_object();
  w.key("q").number(f.ljung_box_q);
  w.key("dof").integer(f.ljung_box_dof);
  w.key("p_value").number(f.ljung_box_p);
  w.key("white").boolean(!f.coloured_headline);
  w.end_object();
  w.key("pitch");
  write_channel(w, f.pitch);
  w.key("yaw");
  write_channel(w, f.yaw);
  w.end_object();
}

/// The primary estimate's keys when it is the least-squares fit.
template <class W>
void write_least_squares(W& w, const FitResult& f, const ReportContext& c) {
  write_primary_estimate(w, table_of(f), f.sigma_basis(), f.correlation, f.covariance);
  w.key("residuals");
  write_least_squares_residuals(w, f);
  w.key("fit").begin_object();
  w.key("loss").string(c.loss.str());
  w.key("n_samples").integer(f.n_samples);
  w.key("n_free").integer(f.n_free);
  w.key("iterations").integer(f.iterations);
  w.key("condition_number").number(f.condition_number);
  w.key("covariance_algorithm").string(f.covariance_algorithm);
  w.end_object();
}

/// The primary estimate's keys when only the graphical method ran.
template <class W>
void write_graphical_primary(W& w, const GraphicalResult& g, const GraphicalExtras& x) {
  write_primary_estimate(w, table_of(g), "graphical", x.correlation, g.covariance);
  w.key("residuals").begin_object();
  write_rms_and_noise(w, x.pitch_rms_mrad, x.yaw_rms_mrad, g.noise_mrad, g.noise_mrad);
  w.end_object();
}

/// The "graphical" object: the graphical method's estimates, readings and mallaunch rate.
template <class W>
void write_graphical(W& w, const GraphicalResult& g, const GraphicalExtras& x, const Mallaunch& m) {
  w.begin_object();
  w.key("estimates");
  write_estimates(w, table_of(g));
  w.key("correlations");
  write_correlations(w, x.correlation);
  w.key("readings").begin_object();
  for (const Reading& r : g.readings) {
    w.any_key(r.name).begin_object();
    w.key("value").number(r.value);
    w.key("sigma").number(r.sigma);
    w.key("unit").string(r.unit);
    w.end_object();
  }
  w.end_object();
  w.key("eog_reading").string(g.eog_reading == EogReading::kCurve ? "curve" : "local-line");
  w.key("curve_terms").integer(g.n_curve_terms);
  w.key("curve_rms_mrad").number(g.curve_rms_mrad);
  w.key("noise_mrad").number(g.noise_mrad);
  w.key("residuals").begin_object();
  w.key("pitch_rms_mrad").number(x.pitch_rms_mrad);
  w.key("yaw_rms_mrad").number(x.yaw_rms_mrad);
  w.end_object();
  w.key("mallaunch");
  write_mallaunch(w, m);
  w.end_object();
}

/// The "rocket_uncertainty" object: the three sigmas of each estimate and of |omega'|, and
/// each toleranced factor's share (docs/tolerances.md).
template <class W>
void write_rocket_uncertainty(W& w, const RocketUncertainty& u) {
  w.begin_object();
  w.key("rate_mrad_s").begin_object();
  w.key("sigma_data").number(u.rate_sigma_data_mrad_s);
  w.key("sigma_rocket").number(u.rate_sigma_rocket_mrad_s);
  w.key("sigma_combined").number(u.rate_sigma_combined_mrad_s);
  w.key("sigma_rocket_linearised").number(u.rate_sigma_rocket_linearised_mrad_s);
  w.key("tangent_miss").number(u.tangent_miss_mrad_s);
  w.end_object();
  w.key("method").string(rocket_sigma_method_name(u.method));
  w.key("draws").integer(u.draws);
  w.key("estimates").begin_object();
  for (int j = 0; j < kNumParams; ++j) {
    w.key(json_keys()[static_cast<std::size_t>(j)]).begin_object();
    w.key("sigma_data").number(u.sigma_data(j));
    w.key("sigma_rocket").number(u.sigma_rocket(j));
    w.key("sigma_combined").number(u.sigma_combined(j));
    w.end_object();
  }
  w.end_object();
  if (u.dominant.empty()) {
    w.key("dominant").null();
  } else {
    w.key("dominant").string(u.dominant);
  }
  w.key("factors").begin_array();
  for (const FactorEffect& e : u.factors) {
    w.begin_object();
    w.key("name").string(e.name);
    w.key("tolerance").number(e.tolerance);
    w.key("rate_sigma_mrad_s").number(e.rate_sigma_mrad_s);
    w.key("d_rate_d_factor_mrad_s").number(e.d_magnitude_mrad_s);
    w.end_object();
  }
  w.end_array();
  w.end_object();
}

/// The "validation" object: the held-out prediction against the noise (validation.hpp).
template <class W>
void write_validation(W& w, const Validation& v) {
  w.begin_object();
  w.key("after_ms").number(v.after_ms);
  w.key("n").integer(v.n);
  w.key("rms_mrad").number(v.rms_mrad);
  w.key("noise_mrad").number(v.noise_mrad);
  w.key("ratio").number(v.ratio);
  w.key("expected_ratio").number(v.expected_ratio);
  w.end_object();
}

/// docs/json-schema.md, `data_quality` and `data_quality_handling` (the same keys as
/// quality_report.hpp's data_quality_json writes for diagnose).
template <class W>
void write_data_quality(W& w, const DataQuality& q) {
  w.key("data_quality").begin_array();
  for (const QualityFinding& f : q.findings) {
    w.begin_object();
    w.key("kind").string(to_string(f.kind));
    w.key("channel").string(f.channel);
    w.key("t_ms").number(f.t_ms);
    w.key("n").integer(f.n);
    w.key("detail").string(f.detail);
    w.key("excluded").integer(f.excluded);
    w.key("effect").string(f.effect());
    w.end_object();
  }
  w.end_array();
  w.key("data_quality_handling");
  if (!q.handled()) {
    w.null();
    return;
  }
  w.begin_object();
  w.key("excluded").integer(q.excluded);
  for (const auto& [key, rate] : {std::pair{"before", &q.before}, std::pair{"after", &q.after}}) {
    w.key(key);
    if (!*rate) {
      w.null();
      continue;
    }
    w.begin_object();
    w.key("total_rate_mrad_s").number((*rate)->magnitude_mrad_s);
    w.key("sigma_mrad_s").number((*rate)->sigma_mrad_s);
    w.end_object();
  }
  w.key("before_note");
  if (q.before) {
    w.null();
  } else {
    w.string(q.before_note);
  }
  w.end_object();
}

/// The whole report object (no trailing newline); "description" ends the "rocket" object
/// when given (lever-fit --json --print-rocket).
template <class W>
void write_report(W& w, const Report& report, const std::string* rocket_description) {
  std::optional<GraphicalExtras> extras;
  if (report.graphical) extras = graphical_extras(report);
  w.begin_object();
  w.key("schema").string("lever-fit/3");
  w.key("input");
  write_input(w, report);
  w.key("rocket");
  write_rocket(w, report, rocket_description);
  w.key("method").string(to_string(report.context.method));
  if (report.least_squares) {
    write_least_squares(w, *report.least_squares, report.context);
  } else {
    write_graphical_primary(w, *report.graphical, *extras);
  }
  w.key("mallaunch");
  write_mallaunch(w, report.mallaunch());
  if (report.rocket_uncertainty) {
    w.key("rocket_uncertainty");
    write_rocket_uncertainty(w, *report.rocket_uncertainty);
  }
  if (report.graphical) {
    w.key("graphical");
    write_graphical(w, *report.graphical, *extras, *report.graphical_mallaunch);
  }
  w.key("validation");
  if (report.validation) {
    write_validation(w, *report.validation);
  } else {
    w.null();
  }
  write_data_quality(w, report.data_quality);
  w.key("warnings").strings(report.warnings);
  w.end_object();
}

json tree_of(const Report& report, const std::string* rocket_description) {
  json j;
  JsonTree w(j);
  write_report(w, report, rocket_description);
  return j;
}

}  // namespace

json to_json(const Report& report) { return tree_of(report, nullptr); }

json goal_json(const GoalAssessment& goal) {
  json j;
  JsonTree w(j);
  write_goal(w, goal);
  return j;
}

json mallaunch_core_json(const MallaunchCore& core) {
  json j;
  JsonTree w(j);
  w.begin_object();
  write_mallaunch_core(w, core);
  w.end_object();
  return j;
}

std::string json_text(const Report& report, const std::string* rocket_description) {
  try {
    std::string out;
    out.reserve(12 * 1024);
    JsonText w(out, true);
    write_report(w, report, rocket_description);
    out += '\n';
    return out;
  } catch (const NotUtf8&) {
    return tree_of(report, rocket_description).dump(2) + "\n";  // throws nlohmann's type_error
  }
}

void append_json_line(std::string& out, const Report& report) {
  const std::size_t start = out.size();
  try {
    JsonText w(out, false);
    write_report(w, report, nullptr);
  } catch (const NotUtf8&) {
    out.resize(start);
    out += to_json(report).dump(-1, ' ', false, json::error_handler_t::replace);
  }
}

std::string json_line(const Report& report) {
  std::string out;
  out.reserve(6 * 1024);
  append_json_line(out, report);
  return out;
}

}  // namespace lever
