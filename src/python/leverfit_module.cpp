// The `leverfit` Python module: pybind11 bindings of the typed library API,
// no logic of its own beyond turning Python arguments into the library's types and its
// results into numpy arrays and dicts. Errors keep the CLI's one-line messages: InputError
// (the CLI's exit 3), FitError (exit 4) and ModelError carry exactly the text `lever-fit`
// prints after "lever-fit: ". Usage: docs/python.md.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "lever/errors.hpp"
#include "lever/estimation/detection.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_factors.hpp"
#include "lever/model/two_body.hpp"
#include "lever/pool/pool.hpp"
#include "lever/pool/pool_report.hpp"
#include "lever/report/diagnosis_report.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/html.hpp"
#include "lever/report/quality_report.hpp"
#include "lever/report/report.hpp"
#include "lever/report/report_json.hpp"
#include "lever/sim/simulate.hpp"
#include "record_from_arrays.hpp"

#ifndef LEVER_VERSION
#error "LEVER_VERSION (the project version) is set by CMakeLists.txt"
#endif

namespace py = pybind11;

namespace leverfit {
namespace {

using lever::FitError;
using lever::InputError;
using lever::ModelError;

py::array_t<double> vector_array(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

py::array_t<double> params_array(const lever::Params& p) {
  py::array_t<double> a(lever::kNumParams);
  for (int j = 0; j < lever::kNumParams; ++j) a.mutable_data()[j] = p(j);
  return a;
}

py::array_t<double> matrix_array(const Eigen::MatrixXd& m) {
  py::array_t<double> a({m.rows(), m.cols()});
  auto w = a.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    for (Eigen::Index k = 0; k < m.cols(); ++k) w(i, k) = m(i, k);
  }
  return a;
}

/// A JSON value as Python objects, key order kept (dicts keep insertion order).
py::object to_python(const nlohmann::ordered_json& j) {
  switch (j.type()) {
    case nlohmann::ordered_json::value_t::null: return py::none();
    case nlohmann::ordered_json::value_t::boolean: return py::bool_(j.get<bool>());
    case nlohmann::ordered_json::value_t::number_integer: return py::int_(j.get<std::int64_t>());
    case nlohmann::ordered_json::value_t::number_unsigned: return py::int_(j.get<std::uint64_t>());
    case nlohmann::ordered_json::value_t::number_float: return py::float_(j.get<double>());
    case nlohmann::ordered_json::value_t::string: return py::str(j.get<std::string>());
    case nlohmann::ordered_json::value_t::array: {
      py::list l;
      for (const auto& e : j) l.append(to_python(e));
      return l;
    }
    case nlohmann::ordered_json::value_t::object: {
      py::dict d;
      for (const auto& [k, v] : j.items()) d[py::str(k)] = to_python(v);
      return d;
    }
    default: return py::none();
  }
}

/// The rocket argument: a Rocket, a preset name or TOML path (relative to `base_dir`), or
/// none (the record's `# rocket:` line). `source` receives the name the report shows.
lever::Rocket resolve(const py::object& rocket, const lever::LeverRecord& record, const std::filesystem::path& csv_path,
                      std::string& source) {
  if (py::isinstance<lever::Rocket>(rocket)) {
    const lever::Rocket r = rocket.cast<lever::Rocket>();
    source = r.name;
    return r;
  }
  const std::string flag = rocket.is_none() ? std::string() : py::str(rocket).cast<std::string>();
  return lever::rocket_for_record(flag, record.rocket_ref, csv_path, &source);
}

/// The data argument: a path (str or os.PathLike) to a lever-csv file, or a mapping of arrays
/// (record_from_arrays.hpp). `path` receives the name used in messages and reports.
lever::LeverRecord load(const py::object& data, bool drop_before_eog, std::string& path) {
  if (py::isinstance<py::str>(data) || py::hasattr(data, "__fspath__")) {
    path = py::str(py::module_::import("os").attr("fspath")(data)).cast<std::string>();
    lever::ReadOptions o;
    o.drop_before_eog = drop_before_eog;
    o.keep_unordered_times = true;  // the data-quality checks report and handle them
    return lever::read_lever_csv(path, o);
  }
  if (!py::isinstance<py::dict>(data) && !py::hasattr(data, "keys")) {
    throw py::type_error("data must be a lever-csv path or a mapping of arrays (time_ms or time_s, pitch_mrad, yaw_mrad)");
  }
  path = kArraysSource;
  ArrayColumns cols;
  const py::dict d = py::dict(data);
  for (const auto& [key, value] : d) {
    const std::string k = py::str(key).cast<std::string>();
    if (k == "t_eog_ms") {
      cols.t_eog_ms = value.cast<double>();
    } else if (k == "flight") {
      cols.flight = py::str(value).cast<std::string>();
    } else if (k == "rocket") {
      cols.rocket_ref = py::str(value).cast<std::string>();
    } else {
      const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(value);
      if (!a || a.ndim() != 1) throw py::value_error(fmt::format("{}: column {} must be a 1-D array of numbers", kArraysSource, k));
      cols.columns.emplace_back(k, std::vector<double>(a.data(), a.data() + a.size()));
    }
  }
  return record_from_arrays(cols, drop_before_eog);
}

/// A fit as Python sees it: the Report of fit_flight (which owns its model) and the rocket.
struct Fit {
  lever::Report report;
  lever::Rocket rocket;
};

/// The goal arguments as the CLI checks them (ValueError naming the argument).
lever::GoalRequest checked_goal(std::optional<double> goal_mrad_s, double confidence) {
  if (goal_mrad_s && !lever::goal_spec_problem({*goal_mrad_s, lever::kGoalConfidence}).empty())
    throw py::value_error(fmt::format("goal_mrad_s must be a rate above 0 mrad/s (got {})", *goal_mrad_s));
  if (!lever::goal_spec_problem({lever::kMallaunchGoal_mrad_s, confidence}).empty())
    throw py::value_error(fmt::format("confidence must lie between 0.5 and 1, exclusive (got {})", confidence));
  return {goal_mrad_s, confidence};
}

std::shared_ptr<Fit> fit(const py::object& data, const py::object& rocket, const std::string& method,
                         const std::optional<std::map<std::string, double>>& fix, const std::optional<std::string>& loss,
                         std::optional<double> t_max_ms, std::optional<double> pitch_noise_mrad,
                         std::optional<double> yaw_noise_mrad, bool drop_before_eog,
                         std::optional<double> validate_after_ms, std::optional<double> goal_mrad_s,
                         double confidence) {
  // The invocation (the CLI's usage errors: ValueError here).
  lever::FlightOptions options;
  options.goal = checked_goal(goal_mrad_s, confidence);
  if (method == "least-squares" || method == "lsq") {
    options.method = lever::Method::kLeastSquares;
  } else if (method == "graphical") {
    options.method = lever::Method::kGraphical;
  } else if (method == "both") {
    options.method = lever::Method::kBoth;
  } else {
    throw py::value_error(fmt::format("method: unknown method '{}' (use least-squares, graphical or both)", method));
  }
  if (fix) {
    for (const auto& [name, value] : *fix) {
      const int j = lever::param_index(name);
      if (j < 0) throw py::value_error(fmt::format("fix: unknown parameter '{}'", name));
      if (!std::isfinite(value)) throw py::value_error(fmt::format("fix: {} must be finite", name));
      options.fit.fixed[static_cast<std::size_t>(j)] = value;
    }
  }
  if (loss) {
    try {
      options.fit.loss = lever::parse_loss(*loss);
    } catch (const std::invalid_argument& e) {
      throw py::value_error(e.what());
    }
  }
  for (const auto& [v, name] : {std::pair{t_max_ms, "t_max_ms"}, std::pair{pitch_noise_mrad, "pitch_noise_mrad"},
                                std::pair{yaw_noise_mrad, "yaw_noise_mrad"},
                                std::pair{validate_after_ms, "validate_after_ms"}}) {
    if (v && !(std::isfinite(*v) && *v > 0.0)) throw py::value_error(fmt::format("{} must be a positive number (got {})", name, *v));
  }
  options.fit.pitch_noise_mrad = pitch_noise_mrad;
  options.fit.yaw_noise_mrad = yaw_noise_mrad;
  options.t_max_ms = t_max_ms;
  options.validate_after_ms = validate_after_ms;

  // The input (InputError), then the typed core every front end calls (report/flight.hpp).
  std::string path;
  const lever::LeverRecord record = load(data, drop_before_eog, path);
  auto out = std::make_shared<Fit>();
  std::string rocket_source;
  out->rocket = resolve(rocket, record, path, rocket_source);
  out->report = lever::fit_flight(record, out->rocket, std::move(rocket_source), options);
  return out;
}

/// One channel's samples and (least squares) residuals, as arrays.
py::dict channel_dict(const lever::ChannelSamples& s, const lever::ChannelFit* f) {
  py::dict d;
  d["time_ms"] = vector_array(s.time_ms);
  d["t_s"] = vector_array(s.t_s);
  d["value_mrad"] = vector_array(s.value_mrad);
  if (f != nullptr) {
    d["model_mrad"] = vector_array(f->model_mrad);
    d["residual_mrad"] = vector_array(f->residual_mrad);
    d["noise_mrad"] = f->noise_mrad;
    d["rms_mrad"] = f->rms_mrad;
  }
  return d;
}

std::shared_ptr<lever::Rocket> rocket_preset(const std::string& name) { return std::make_shared<lever::Rocket>(lever::rocket_preset(name)); }
std::shared_ptr<lever::Rocket> rocket_from_toml(const std::filesystem::path& path) {
  return std::make_shared<lever::Rocket>(lever::load_rocket_file(path));
}

/// A simulated flight as the mapping of arrays fit() takes (NaN = no sample).
py::dict simulate(const py::object& rocket, double pitch0_mrad, double yaw0_mrad, double pitch_rate0_mrad_s,
                  double yaw_rate0_mrad_s, double alpha_y_mrad, double alpha_z_mrad, double t_end_ms, double dt_ms,
                  const std::string& model, double noise_mrad, std::uint64_t seed, const std::string& flight) {
  lever::SimRequest req;
  if (py::isinstance<lever::Rocket>(rocket)) {
    req.rocket = rocket.cast<lever::Rocket>();
    req.rocket_ref = req.rocket.name;
  } else {
    req.rocket_ref = py::str(rocket).cast<std::string>();
    req.rocket = lever::resolve_rocket(req.rocket_ref);
  }
  req.flight = flight;
  lever::Params display;
  display << pitch0_mrad, yaw0_mrad, pitch_rate0_mrad_s, yaw_rate0_mrad_s, alpha_y_mrad, alpha_z_mrad;
  req.truth = lever::to_si(display);
  req.t_end_ms = t_end_ms;
  req.dt_ms = dt_ms;
  if (model == "closed-form") {
    req.model = lever::SimModel::kClosedForm;
  } else if (model == "nonlinear") {
    req.model = lever::SimModel::kNonlinear;
  } else {
    throw py::value_error(fmt::format("model: unknown model '{}' (use closed-form or nonlinear)", model));
  }
  req.noise_mrad = noise_mrad;
  req.seed = seed;
  const lever::LeverRecord r = lever::simulate_flight(req);
  const ArrayColumns cols = arrays_from_record(r);
  py::dict d;
  for (const auto& [name, values] : cols.columns) d[py::str(name)] = vector_array(values);
  d["t_eog_ms"] = r.t_eog_ms;
  d["flight"] = r.flight;
  d["rocket"] = r.rocket_ref;
  return d;
}

/// The discrepancy workflow on a record (lever-fit diagnose FILE).
struct Diagnosis {
  lever::DiagnoseResult result;
  std::string path;
  lever::Rocket rocket;
  lever::FitSamples samples;  ///< the record's samples after its t_eog, as diagnose_flight takes them
  double significance = 0.01;
  std::vector<lever::DetectionLimit> limits;  ///< what the record could not have seen
};

std::shared_ptr<Diagnosis> diagnose(const py::object& data, const py::object& rocket,
                                    const std::optional<std::vector<std::string>>& effects, double significance,
                                    int max_effects, double noise_mrad, bool drop_before_eog,
                                    std::optional<double> goal_mrad_s, double confidence) {
  const lever::GoalRequest goal = checked_goal(goal_mrad_s, confidence);
  if (!(significance > 0.0 && significance < 1.0)) {
    throw py::value_error(fmt::format("significance must be between 0 and 1 (got {})", significance));
  }
  if (max_effects < 0 || max_effects > lever::effect_count()) {
    throw py::value_error(fmt::format("max_effects must be 0..{} (got {})", lever::effect_count(), max_effects));
  }
  if (!(std::isfinite(noise_mrad) && noise_mrad >= 0.0)) {
    throw py::value_error(fmt::format("noise_mrad must be >= 0 (got {})", noise_mrad));
  }
  lever::DiagnoseOptions options;
  options.significance = significance;
  options.max_effects = max_effects;
  if (effects) {
    for (const std::string& name : *effects) {
      const auto e = lever::effect_from_name(name);
      if (!e) throw py::value_error(fmt::format("effects: unknown effect '{}'", name));
      options.candidates.push_back(*e);
    }
  }
  options.noise_mrad = noise_mrad;
  auto out = std::make_shared<Diagnosis>();
  const lever::LeverRecord record = load(data, drop_before_eog, out->path);
  std::string source;
  const lever::Rocket r = resolve(rocket, record, out->path, source);
  options.goal = lever::goal_spec(goal, r);
  out->result = lever::diagnose_flight(record, r, options);
  out->rocket = r;
  out->samples = lever::select_samples(record);
  out->significance = significance;
  out->limits = lever::detection_limits_after(r, out->result.samples_used, out->result, options);
  return out;
}

/// leverfit.pool: the archive pooled as `lever-fit pool` pools it; the pool.json object.
py::object pool(const std::vector<std::filesystem::path>& files, const std::vector<std::string>& share,
                const py::object& rocket, std::optional<double> t_max_ms, bool priors,
                const std::optional<std::string>& loss, const std::vector<std::string>& per_flight,
                const std::string& large_motion) {
  lever::PoolOptions options;
  try {
    options.large_motion = lever::parse_large_motion_mode(large_motion);
  } catch (const std::invalid_argument& e) {
    throw ModelError(fmt::format("large_motion: {}", e.what()));
  }
  options.defect_jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  try {
    options.per_flight = lever::parse_per_flight(per_flight);
  } catch (const std::invalid_argument& e) {
    throw ModelError(fmt::format("per_flight: {}", e.what()));
  }
  if (loss) {
    try {
      options.fit.loss = lever::parse_loss(*loss);
    } catch (const std::invalid_argument& e) {
      throw ModelError(fmt::format("loss: {}", e.what()));
    }
  }
  for (const std::string& name : share) {
    const int i = lever::rocket_factor_index(name);
    if (i < 0) {
      throw ModelError(fmt::format("share: '{}' is not a rocket factor (factors: {})", name,
                                   fmt::join(lever::rocket_factor_names(), ", ")));
    }
    options.share.push_back(i);
  }
  options.t_max_ms = t_max_ms;
  options.priors = priors;
  std::vector<std::string> inputs;
  for (const auto& f : files) inputs.push_back(f.string());
  const std::string flag = rocket.is_none() ? std::string() : py::str(rocket).cast<std::string>();
  lever::PoolResult result;
  {
    py::gil_scoped_release release;  // a large archive takes seconds
    result = lever::pool_archive(inputs, flag, options);
  }
  return to_python(lever::pool_json(result));
}

// The library's errors with the CLI's messages; InputError is also a ValueError.
void bind_errors(py::module_& m) {
  static py::exception<InputError> input_error(m, "InputError", PyExc_ValueError);
  static py::exception<FitError> fit_error(m, "FitError", PyExc_RuntimeError);
  static py::exception<ModelError> model_error(m, "ModelError", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InputError& e) {
      input_error(e.what());
    } catch (const FitError& e) {
      fit_error(e.what());
    } catch (const ModelError& e) {
      model_error(e.what());
    }
  });
}

void bind_rocket(py::module_& m) {
  py::class_<lever::Rocket, std::shared_ptr<lever::Rocket>>(m, "Rocket", "Rocket v1 parameters (formats.md section 2)")
      .def_static("preset", &rocket_preset, py::arg("name"), "a built-in preset: 'gem7' or 'gem8'")
      .def_static("from_toml", &rocket_from_toml, py::arg("path"), "load and validate a rocket v1 TOML file")
      .def_static("presets", &lever::preset_names, "the names of the built-in presets")
      .def_readonly("name", &lever::Rocket::name, "the rocket's name")
      .def_readonly("stiffness_N_m_per_rad", &lever::Rocket::stiffness_N_m_per_rad, "joint stiffness k, N m/rad")
      .def_readonly("damping_N_m_s_per_rad", &lever::Rocket::damping_N_m_s_per_rad, "joint damping c, N m s/rad")
      .def_readonly("thrust_N", &lever::Rocket::thrust_N, "thrust at EOG, N")
      .def_readonly("spin_rate_rad_s", &lever::Rocket::spin_rate_rad_s, "spin rate, rad/s")
      .def_property_readonly("c_factor", [](const lever::Rocket& r) { return lever::TwoBodyModel(r).momentum_c_factor(); },
                             "C from the angular momentum at EOG: the factor the mallaunch rate applies")
      .def_property_readonly("precession_share", [](const lever::Rocket& r) { return lever::TwoBodyModel(r).precession_share(); },
                             "the precession mode's share of the EOG state: the mean rate while the bending lasts (not C)")
      .def_property_readonly("tolerances",
                             [](const lever::Rocket& r) {
                               py::dict d;
                               for (int i = 0; i < lever::kNumRocketFactors; ++i) {
                                 const double t = r.tolerance[static_cast<std::size_t>(i)];
                                 if (t > 0.0) d[py::str(lever::rocket_factor_names()[static_cast<std::size_t>(i)])] = t;
                               }
                               return d;
                             },
                             "the [tolerance] table: relative 1-sigma per rocket factor (only those given)")
      .def("describe", &lever::describe, "the rocket as `lever-fit --print-rocket` describes it")
      .def("__repr__", [](const lever::Rocket& r) { return fmt::format("<leverfit.Rocket '{}'>", r.name); });
}

/// A member of the report's JSON object (`mallaunch`, `validation`, ...) as Python objects, the keys
/// of `--json`; None when absent or null.
py::object json_member(const lever::Report& report, const char* key) {
  const auto j = lever::to_json(report);
  if (!j.contains(key) || j[key].is_null()) return py::none();
  return to_python(j[key]);
}

/// One line with the headline: what `repr(fit)` shows in a notebook.
std::string fit_repr(const Fit& f) {
  const lever::Report& r = f.report;
  const lever::Mallaunch& m = r.mallaunch();
  return fmt::format(
      "<leverfit.Fit {} {}{} ({}): |omega'| = {:.1f} +- {:.1f} mrad/s vibration-induced, total {:.1f} +- {:.1f} "
      "mrad/s at EOG>",
      r.model->rocket().name, r.context.input_path, r.context.flight.empty() ? "" : " flight " + r.context.flight,
      r.least_squares ? "least squares" : "graphical", m.magnitude_mrad_s, m.sigma_mrad_s,
      m.total.total.magnitude_mrad_s, m.total.total.sigma_mrad_s);
}

void bind_fit(py::module_& m) {
  py::class_<Fit, std::shared_ptr<Fit>> cls(m, "Fit",
                                             "the result of leverfit.fit(): one report, several views. Fit.names and "
                                             "Fit.units (tuples) are the six parameters and their display units, in "
                                             "the order of every array");
  // Constants of the class, not properties: tuples, the same for every fit.
  cls.attr("names") = py::tuple(py::cast(lever::param_names()));
  cls.attr("units") = py::tuple(py::cast(lever::param_units()));
  cls.def_property_readonly("estimates", [](const Fit& f) { return params_array(f.report.value()); },
                             "the six estimates (numpy array; mrad and mrad/s, the order of Fit.names)")
      .def_property_readonly("sigmas", [](const Fit& f) { return params_array(f.report.sigma()); },
                             "their headline 1-sigma (numpy array; 0 for a fixed parameter)")
      .def_property_readonly("covariance", [](const Fit& f) { return matrix_array(f.report.covariance()); },
                             "the headline covariance of the estimates (6 x 6 numpy array, display units)")
      .def_property_readonly("fixed", [](const Fit& f) {
        std::vector<bool> v;
        for (const auto& x : f.report.context.fixed) v.push_back(x.has_value());
        return v;
      }, "which parameters were held (list of six bools)")
      .def_property_readonly("pitch", [](const Fit& f) {
        return channel_dict(f.report.samples.pitch, f.report.least_squares ? &f.report.least_squares->pitch : nullptr);
      }, "pitch samples as arrays: time_ms (file clock), t_s (after EOG), value_mrad, model_mrad, residual_mrad "
         "(data - model), and noise_mrad, rms_mrad")
      .def_property_readonly("yaw", [](const Fit& f) {
        return channel_dict(f.report.samples.yaw, f.report.least_squares ? &f.report.least_squares->yaw : nullptr);
      }, "yaw samples as arrays, the keys of Fit.pitch")
      .def_property_readonly("mallaunch", [](const Fit& f) { return json_member(f.report, "mallaunch"); },
                             "the mallaunch rate: the `mallaunch` object of `--json` (its keys), as a dict")
      .def_property_readonly("goal", [](const Fit& f) { return to_python(lever::goal_json(f.report.mallaunch().goal)); },
                             "the goal decision, as the JSON's mallaunch.goal: mrad_s, p_exceeds, decision "
                             "(meets, exceeds, undecided), confidence, total_rate_interval_mrad_s (docs/goal.md)")
      .def_property_readonly("rocket_uncertainty", [](const Fit& f) { return json_member(f.report, "rocket_uncertainty"); },
                             "sigma(data), sigma(rocket), combined and the dominant factor (as_dict()'s)")
      .def_property_readonly("validation", [](const Fit& f) { return json_member(f.report, "validation"); },
                             "the held-out prediction check of fit(..., validate_after_ms=T): the JSON's `validation` "
                             "dict (after_ms, n, rms_mrad, noise_mrad, ratio, expected_ratio), None without it")
      .def_property_readonly("warnings", [](const Fit& f) { return f.report.warnings; },
                             "the report's warnings, as the CLI prints them")
      .def_property_readonly("data_quality",
                             [](const Fit& f) { return to_python(lever::data_quality_json(f.report.data_quality)); },
                             "the data-quality findings, as JSON `data_quality` (docs/quality.md)")
      .def_property_readonly("rocket", [](const Fit& f) { return f.rocket; }, "the Rocket the fit used")
      .def("as_dict", [](const Fit& f) { return to_python(lever::to_json(f.report)); },
           "the report as `lever-fit FILE --json` writes it (schema lever-fit/3), as Python objects")
      .def("to_json", [](const Fit& f) { return lever::json_text(f.report); },
           "the text `lever-fit FILE --json` prints")
      .def("table", [](const Fit& f) { return lever::format_table(f.report); }, "the text `lever-fit FILE` prints")
      .def("html", [](const Fit& f) { return lever::fit_html(f.report); }, "the page `lever-fit FILE --html` writes")
      .def("residuals_csv", [](const Fit& f) { return lever::residuals_csv(f.report); },
           "the text `lever-fit FILE --residuals` writes")
      .def("model_curves",
           [](const Fit& f, const py::array_t<double, py::array::c_style | py::array::forcecast>& time_ms) {
             if (time_ms.ndim() != 1) throw py::value_error("model_curves: time_ms must be a 1-D array of times in ms");
             std::vector<double> t_s(static_cast<std::size_t>(time_ms.size()));
             for (py::ssize_t i = 0; i < time_ms.size(); ++i) {
               const double t = time_ms.data()[i];
               if (!std::isfinite(t)) throw py::value_error(fmt::format("model_curves: time_ms[{}] is not finite", i));
               t_s[static_cast<std::size_t>(i)] = (t - f.report.context.t_eog_ms) / 1000.0;
             }
             std::vector<double> p, y;
             lever::model_curves(*f.report.model, f.report.value(), t_s, p, y);
             return py::make_tuple(vector_array(p), vector_array(y));
           },
           py::arg("time_ms"),
           "model pitch and yaw (mrad) of the estimate at times time_ms in ms on the file's clock, the clock of "
           "Fit.pitch['time_ms'] (EOG at t_eog_ms)")
      .def("__repr__", &fit_repr)
      .def("_repr_html_", [](const Fit& f) { return lever::fit_html_fragment(f.report); },
           "the body of the `--html` page, for a notebook cell");
}

// The headline of a diagnosis as typed objects (estimation/headline.hpp).
void bind_headline(py::module_& m) {
  py::class_<lever::ModelHeadline>(m, "CredibleModel", "one model the record finds credible, with its BIC weight")
      .def_property_readonly("effects", [](const lever::ModelHeadline& h) { return h.names; },
                             "its catalog effects (names; 'outliers' last when samples were left out; [] the base model)")
      .def_property_readonly("weight", [](const lever::ModelHeadline& h) { return h.weight; },
                             "its weight exp(-dBIC/2), normalised over the credible set")
      .def_property_readonly("bic", [](const lever::ModelHeadline& h) { return h.bic; }, "its BIC")
      .def_property_readonly("value", [](const lever::ModelHeadline& h) { return h.total.total.magnitude_mrad_s; },
                             "the total mallaunch rate at EOG under this model, mrad/s")
      .def_property_readonly("sigma", [](const lever::ModelHeadline& h) { return h.total.total.sigma_mrad_s; },
                             "its 1-sigma, mrad/s")
      .def_property_readonly("rate_mrad_s", [](const lever::ModelHeadline& h) { return h.vibration.magnitude_mrad_s; },
                             "the vibration-induced rate under this model, mrad/s")
      .def_property_readonly("rate_sigma_mrad_s", [](const lever::ModelHeadline& h) { return h.vibration.sigma_mrad_s; },
                             "its 1-sigma, mrad/s")
      .def_property_readonly("coloured_sigma", [](const lever::ModelHeadline& h) { return h.coloured; },
                             "the sigma is the coloured-residual (sandwich) one")
      .def("__repr__", [](const lever::ModelHeadline& h) {
        return fmt::format("<leverfit.CredibleModel {}: weight {:.3f}, total {:.2f} +- {:.2f} mrad/s>",
                           h.names.empty() ? std::string("base") : fmt::format("{}", fmt::join(h.names, " + ")),
                           h.weight, h.total.total.magnitude_mrad_s, h.total.total.sigma_mrad_s);
      });
  py::class_<lever::Headline>(m, "Headline", "the mallaunch rate of a diagnosis, averaged over the credible models")
      .def_property_readonly("value", [](const lever::Headline& h) { return h.total_rate_mrad_s; },
                             "the total mallaunch rate at EOG (every source), model-averaged, mrad/s")
      .def_property_readonly("sigma", [](const lever::Headline& h) { return h.total_sigma_mrad_s; },
                             "its 1-sigma with the between-model spread, mrad/s")
      .def_property_readonly("rate_mrad_s", [](const lever::Headline& h) { return h.rate_mrad_s; },
                             "the vibration-induced rate, model-averaged, mrad/s")
      .def_property_readonly("rate_sigma_mrad_s", [](const lever::Headline& h) { return h.rate_sigma_mrad_s; },
                             "its 1-sigma, mrad/s")
      .def_property_readonly("determined", [](const lever::Headline& h) { return h.determined; },
                             "False when two credible models' totals differ by more than their combined sigma")
      .def_property_readonly("incomplete_model", [](const lever::Headline& h) { return h.incomplete_model; },
                             "the verdict is unexplained: the models are incomplete")
      .def_property_readonly("models", [](const lever::Headline& h) { return h.models; },
                             "the credible models (CredibleModel), lowest BIC first")
      .def_property_readonly("weights", [](const lever::Headline& h) {
        std::vector<double> w;
        for (const auto& x : h.models) w.push_back(x.weight);
        return vector_array(w);
      }, "the credible models' weights (numpy array, the order of models; they sum to 1)")
      .def("__repr__", [](const lever::Headline& h) {
        return fmt::format("<leverfit.Headline total {:.2f} +- {:.2f} mrad/s, {} credible model(s){}>",
                           h.total_rate_mrad_s, h.total_sigma_mrad_s, h.models.size(),
                           h.determined ? "" : ", not determined");
      });
}

/// A fit's residuals as arrays: {"pitch": {"time_ms", "residual_mrad"}, "yaw": {...}}.
py::dict residual_arrays(const lever::FitSamples& samples, const lever::ExtendedFit& fit) {
  py::dict out;
  for (int c = 0; c < 2; ++c) {
    const lever::ChannelSamples& ch = c == 0 ? samples.pitch : samples.yaw;
    py::dict d;
    d["time_ms"] = vector_array(ch.time_ms);
    d["residual_mrad"] = vector_array(c == 0 ? fit.pitch_residual_mrad : fit.yaw_residual_mrad);
    out[c == 0 ? "pitch" : "yaw"] = d;
  }
  return out;
}

std::string diagnosis_repr(const Diagnosis& d) {
  const lever::Headline& h = d.result.headline;
  return fmt::format("<leverfit.Diagnosis {} {}: {}; total |omega| = {:.2f} +- {:.2f} mrad/s at EOG ({} credible "
                     "model(s){})>",
                     d.rocket.name, d.path, lever::verdict_name(d.result.verdict), h.total_rate_mrad_s,
                     h.total_sigma_mrad_s, h.models.size(), h.determined ? "" : ", not determined");
}

void bind_diagnosis(py::module_& m) {
  py::class_<Diagnosis, std::shared_ptr<Diagnosis>>(m, "Diagnosis", "the result of leverfit.diagnose()")
      .def_property_readonly("verdict", [](const Diagnosis& d) { return lever::verdict_name(d.result.verdict); },
                             "'complete', 'explained' or 'unexplained' (docs/diagnose.md §V)")
      .def_property_readonly("verdict_sentence", [](const Diagnosis& d) { return lever::verdict_sentence(d.result); },
                             "the verdict in one sentence, as the report's headline")
      .def_property_readonly("effects", [](const Diagnosis& d) { return d.result.effects_found; },
                             "the effects named, in the order added (catalog names)")
      .def_property_readonly("effects_found", [](const Diagnosis& d) { return d.result.effects_found; },
                             "the same as effects (the JSON's key)")
      .def_property_readonly("alternatives", [](const Diagnosis& d) { return d.result.alternatives; },
                             "other effect sets of the same size that explain the record as well (look-alikes)")
      .def_property_readonly("headline", [](const Diagnosis& d) -> const lever::Headline& { return d.result.headline; },
                             py::return_value_policy::reference_internal,
                             "the mallaunch rate (Headline): value, sigma, determined, the credible models with weights")
      .def_property_readonly("residuals_before", [](const Diagnosis& d) { return residual_arrays(d.samples, d.result.steps.front().fit); },
                             "the base model's residuals: {'pitch': {'time_ms', 'residual_mrad'}, 'yaw': {...}}, numpy "
                             "arrays, time on the file's clock")
      .def_property_readonly("residuals_after", [](const Diagnosis& d) { return residual_arrays(d.result.samples_used, d.result.final_step().fit); },
                             "the final model's residuals, the keys of residuals_before (outliers left out)")
      .def_property_readonly("c_factor", [](const Diagnosis& d) { return d.result.c_factor; },
                             "C of the final model's rocket, from the momentum at EOG")
      .def_property_readonly("steps", [](const Diagnosis& d) { return d.result.steps.size(); },
                             "the number of steps, the base model included")
      .def_property_readonly("significance", [](const Diagnosis& d) { return d.significance; },
                             "the selection's level per round")
      .def_property_readonly("goal", [](const Diagnosis& d) { return to_python(lever::goal_json(d.result.headline.goal)); },
                             "the goal decision on the model-averaged total, as the JSON's mallaunch.goal (docs/goal.md)")
      .def_property_readonly("data_quality",
                             [](const Diagnosis& d) { return to_python(lever::data_quality_json(d.result.data_quality)); },
                             "the data-quality findings, as JSON `data_quality` (docs/quality.md)")
      .def_property_readonly("warnings", [](const Diagnosis& d) { return d.result.warnings; },
                             "every data-quality finding as one line, as JSON `warnings`")
      .def("as_dict",
           [](const Diagnosis& d) { return to_python(lever::diagnosis_json(d.result, d.path, d.rocket.name, d.significance, d.limits)); },
           "the report as `lever-fit diagnose FILE --json` writes it")
      .def("table", [](const Diagnosis& d) { return lever::format_diagnosis(d.result, d.path, d.rocket.name, d.significance, d.limits); },
           "the text `lever-fit diagnose FILE` prints")
      .def("html", [](const Diagnosis& d) {
        return lever::diagnosis_html(d.result, d.rocket, d.samples, d.path, d.significance, d.limits);
      }, "the page `lever-fit diagnose FILE --html` writes")
      .def("__repr__", &diagnosis_repr)
      .def("_repr_html_", [](const Diagnosis& d) {
        return lever::diagnosis_html_fragment(d.result, d.rocket, d.samples, d.path, d.significance, d.limits);
      }, "the body of the `--html` page, for a notebook cell");
}

void bind_functions(py::module_& m) {
  m.def("fit", &fit, py::arg("data"), py::kw_only(), py::arg("rocket") = py::none(), py::arg("method") = "least-squares",
        py::arg("fix") = py::none(), py::arg("loss") = py::none(), py::arg("t_max_ms") = py::none(),
        py::arg("pitch_noise_mrad") = py::none(), py::arg("yaw_noise_mrad") = py::none(),
        py::arg("drop_before_eog") = false, py::arg("validate_after_ms") = py::none(),
        py::arg("goal_mrad_s") = py::none(), py::arg("confidence") = 0.95,
        "Fit the two-body model to a lever-csv file or a mapping of arrays, as `lever-fit FILE` does.");
  m.def("diagnose", &diagnose, py::arg("data"), py::kw_only(), py::arg("rocket") = py::none(),
        py::arg("effects") = py::none(), py::arg("significance") = 0.01, py::arg("max_effects") = 3,
        py::arg("noise_mrad") = 0.0, py::arg("drop_before_eog") = false, py::arg("goal_mrad_s") = py::none(),
        py::arg("confidence") = 0.95, "The discrepancy workflow, as `lever-fit diagnose FILE` runs it.");
  m.def("simulate", &simulate, py::arg("rocket"), py::kw_only(), py::arg("pitch0_mrad") = 0.0, py::arg("yaw0_mrad") = 0.0,
        py::arg("pitch_rate0_mrad_s") = 0.0, py::arg("yaw_rate0_mrad_s") = 0.0, py::arg("alpha_y_mrad") = 0.0,
        py::arg("alpha_z_mrad") = 0.0, py::arg("t_end_ms") = 250.0, py::arg("dt_ms") = 1.0,
        py::arg("model") = "closed-form", py::arg("noise_mrad") = 0.0, py::arg("seed") = 1,
        py::arg("flight") = "simulated", "A synthetic flight as lever-sim makes it, as arrays fit() takes.");
  m.def("pool", &pool, py::arg("files"), py::kw_only(), py::arg("share"), py::arg("rocket") = py::none(),
        py::arg("t_max_ms") = py::none(), py::arg("priors") = true, py::arg("loss") = py::none(),
        py::arg("per_flight") = std::vector<std::string>{}, py::arg("large_motion") = "auto",
        "Pool the flights (folders, manifests or files, as batch walks them) for the shared rocket factors, as "
        "`lever-fit pool` does; returns the pool.json object.");
}

}  // namespace
}  // namespace leverfit

PYBIND11_MODULE(leverfit, m) {
  m.doc() = "lever-fit: two-body reduction of optical-lever data of spinning free-flight rockets (docs/python.md)";
  leverfit::bind_errors(m);
  leverfit::bind_rocket(m);
  m.attr("__version__") = LEVER_VERSION;
  leverfit::bind_fit(m);
  leverfit::bind_headline(m);
  leverfit::bind_diagnosis(m);
  leverfit::bind_functions(m);
}
