// The discrepancy workflow; statistics and selection rules in docs/diagnose.md.
#include "lever/estimation/discrepancy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <ceres/ceres.h>
#include <Eigen/Dense>
#include <fmt/format.h>

#include "lever/errors.hpp"

namespace lever {

namespace rt = residual_tests;

double ExtendedFit::value(const std::string& name) const {
  for (std::size_t i = 0; i < params.size(); ++i)
    if (params[i].name == name) return theta(static_cast<Eigen::Index>(i));
  return std::numeric_limits<double>::quiet_NaN();
}

double ExtendedFit::sigma_of(const std::string& name) const {
  for (std::size_t i = 0; i < params.size(); ++i)
    if (params[i].name == name) return sigma(static_cast<Eigen::Index>(i));
  return std::numeric_limits<double>::quiet_NaN();
}

namespace {

struct Data {
  std::vector<double> tp, ty;  // s after EOG
  Eigen::VectorXd d;           // pitch then yaw, mrad
  Eigen::Index np = 0, ny = 0;
};

Data gather(const FitSamples& samples) {
  Data data;
  data.tp = samples.pitch.t_s;
  data.ty = samples.yaw.t_s;
  data.np = static_cast<Eigen::Index>(data.tp.size());
  data.ny = static_cast<Eigen::Index>(data.ty.size());
  data.d.resize(data.np + data.ny);
  for (Eigen::Index i = 0; i < data.np; ++i) data.d(i) = samples.pitch.value_mrad[static_cast<std::size_t>(i)];
  for (Eigen::Index i = 0; i < data.ny; ++i) data.d(data.np + i) = samples.yaw.value_mrad[static_cast<std::size_t>(i)];
  return data;
}

// Stacked design G (pitch rows, then yaw rows) for the nonlinear parameters nl.
Eigen::MatrixXd stacked_design(const ExtendedModel& model, const Data& data, const Eigen::VectorXd& nl) {
  Eigen::MatrixXd gp, gy;
  model.design(nl, data.tp, data.ty, gp, gy);
  Eigen::MatrixXd G(data.np + data.ny, model.num_linear());
  G.topRows(data.np) = gp;
  G.bottomRows(data.ny) = gy;
  return G;
}

// §G: grids on which a new nonlinear parameter is located before the joint refinement; its
// response is oscillatory (a frequency, a phase), so a local solver from the neutral value
// could stop in a wrong valley. Ranges are what the workflow can find.
std::vector<double> locating_grid(const std::string& name) {
  std::vector<double> g;
  auto log_grid = [&](double lo, double hi, int n) {
    for (int i = 0; i < n; ++i) g.push_back(lo * std::pow(hi / lo, i / double(n - 1)));
  };
  if (name == "spin_accel_rad_s2") {
    for (int i = -30; i <= 30; ++i) g.push_back(10.0 * i);
  } else if (name == "stiffness_factor") {
    log_grid(0.6, 1.7, 105);
  } else if (name == "damping_factor") {
    log_grid(0.1, 30.0, 40);
  } else if (name == "eog_offset_ms") {
    for (int i = -20; i <= 20; ++i) g.push_back(0.5 * i);
  }
  return g;  // aero_k: the response is smooth in K, no grid needed
}

class ExtendedCost : public ceres::CostFunction {
 public:
  ExtendedCost(const ExtendedModel& model, const Data& data) : model_(model), data_(data) {
    set_num_residuals(static_cast<int>(data.d.size()));
    mutable_parameter_block_sizes()->push_back(model.num_linear());
    if (model.num_nonlinear() > 0) mutable_parameter_block_sizes()->push_back(model.num_nonlinear());
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const int nlin = model_.num_linear(), nnl = model_.num_nonlinear();
    const Eigen::Map<const Eigen::VectorXd> lin(parameters[0], nlin);
    Eigen::VectorXd nl(nnl);
    for (int k = 0; k < nnl; ++k) nl(k) = parameters[1][k];
    Eigen::MatrixXd G;
    try {
      G = stacked_design(model_, data_, nl);
    } catch (const std::exception&) {
      return false;  // e.g. a stiffness factor so small that the model degenerates
    }
    const Eigen::Index n = data_.d.size();
    Eigen::Map<Eigen::VectorXd> r(residuals, n);
    r = G * lin - data_.d;
    if (!r.allFinite()) return false;
    if (jacobians == nullptr) return true;
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(jacobians[0], n, nlin);
      J = G;
    }
    if (nnl > 0 && jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(jacobians[1], n, nnl);
      for (int k = 0; k < nnl; ++k) {
        const double h = model_.params()[static_cast<std::size_t>(nlin + k)].fd_step;
        Eigen::VectorXd up = nl, down = nl;
        up(k) += h;
        down(k) -= h;
        try {
          J.col(k) = (stacked_design(model_, data_, up) - stacked_design(model_, data_, down)) * lin / (2.0 * h);
        } catch (const std::exception&) {
          return false;
        }
      }
    }
    return true;
  }

 private:
  const ExtendedModel& model_;
  const Data& data_;
};

double ljung_box_both(const std::vector<double>& rp, const std::vector<double>& ry, rt::TestResult* out) {
  const rt::TestResult a = rt::ljung_box(rp, rt::default_lags(rp.size()));
  const rt::TestResult b = rt::ljung_box(ry, rt::default_lags(ry.size()));
  rt::TestResult both;
  both.statistic = a.statistic + b.statistic;
  both.dof = a.dof + b.dof;
  both.p_value = rt::chi2_sf(both.statistic, both.dof);
  if (out) *out = both;
  return both.p_value;
}

double rms(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

}  // namespace

ExtendedFit fit_extended(const ExtendedModel& model, const FitSamples& samples, const Eigen::VectorXd& start) {
  const Data data = gather(samples);
  const int nlin = model.num_linear(), nnl = model.num_nonlinear(), p = model.num_params();
  const auto n = static_cast<int>(data.d.size());
  if (n <= p) throw FitError(fmt::format("{} samples cannot determine the {} parameters of the extended model", n, p));

  Eigen::VectorXd lin = start.head(nlin), nl = start.tail(nnl);
  auto profile_rss = [&](const Eigen::VectorXd& nl_value, Eigen::VectorXd* lin_out) {
    const Eigen::MatrixXd G = stacked_design(model, data, nl_value);
    const Eigen::VectorXd x = G.colPivHouseholderQr().solve(data.d);
    if (lin_out) *lin_out = x;
    return (G * x - data.d).squaredNorm();
  };
  // Locate each new (still neutral) nonlinear parameter on its grid, the linear ones solved.
  for (int k = 0; k < nnl; ++k) {
    const ExtendedParamInfo& info = model.params()[static_cast<std::size_t>(nlin + k)];
    if (nl(k) != info.neutral) continue;
    double best = std::numeric_limits<double>::infinity();
    double best_value = nl(k);
    for (double g : locating_grid(info.name)) {
      Eigen::VectorXd trial = nl;
      trial(k) = g;
      double rss = std::numeric_limits<double>::infinity();
      try {
        rss = profile_rss(trial, nullptr);
      } catch (const std::exception&) {
        continue;
      }
      if (rss < best) {
        best = rss;
        best_value = g;
      }
    }
    nl(k) = best_value;
  }
  profile_rss(nl, &lin);  // a consistent linear start for the joint refinement

  // Joint refinement of all parameters in Ceres (linear ones with their exact Jacobian,
  // nonlinear ones by central differences).
  std::vector<double> lin_block(lin.data(), lin.data() + nlin), nl_block(nl.data(), nl.data() + nnl);
  ceres::Problem problem;
  auto* cost = new ExtendedCost(model, data);
  if (nnl > 0) {
    problem.AddResidualBlock(cost, nullptr, lin_block.data(), nl_block.data());
  } else {
    problem.AddResidualBlock(cost, nullptr, lin_block.data());
  }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 100;
  options.function_tolerance = 1e-12;
  options.parameter_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.logging_type = ceres::SILENT;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  if (!summary.IsSolutionUsable()) throw FitError(fmt::format("extended fit failed: {}", summary.message));

  ExtendedFit fit;
  fit.effects = model.effects();
  fit.params = model.params();
  fit.theta.resize(p);
  for (int i = 0; i < nlin; ++i) fit.theta(i) = lin_block[static_cast<std::size_t>(i)];
  for (int i = 0; i < nnl; ++i) fit.theta(nlin + i) = nl_block[static_cast<std::size_t>(i)];

  // Residuals and the Jacobian at the solution, for the covariance.
  Eigen::VectorXd r(n);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> J0(n, nlin), J1(n, std::max(nnl, 1));
  double* jac[2] = {J0.data(), J1.data()};
  const double* par[2] = {lin_block.data(), nl_block.data()};
  if (!cost->Evaluate(par, r.data(), jac)) throw FitError("extended fit: the model cannot be evaluated at the solution");
  Eigen::MatrixXd J(n, p);
  J.leftCols(nlin) = J0;
  if (nnl > 0) J.rightCols(nnl) = J1.leftCols(nnl);

  fit.n = n;
  fit.p = p;
  fit.rss = r.squaredNorm();
  fit.noise_mrad = std::sqrt(fit.rss / (n - p));
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinV);
  const Eigen::VectorXd sv = svd.singularValues();
  Eigen::VectorXd inv2(sv.size());
  for (Eigen::Index i = 0; i < sv.size(); ++i) inv2(i) = sv(i) > sv(0) * 1e-12 ? 1.0 / (sv(i) * sv(i)) : 0.0;
  fit.covariance = fit.noise_mrad * fit.noise_mrad * svd.matrixV() * inv2.asDiagonal() * svd.matrixV().transpose();
  fit.sigma = fit.covariance.diagonal().cwiseSqrt();

  fit.pitch_residual_mrad.resize(static_cast<std::size_t>(data.np));
  fit.yaw_residual_mrad.resize(static_cast<std::size_t>(data.ny));
  fit.pitch_model_mrad.resize(static_cast<std::size_t>(data.np));
  fit.yaw_model_mrad.resize(static_cast<std::size_t>(data.ny));
  for (Eigen::Index i = 0; i < data.np; ++i) {
    fit.pitch_residual_mrad[static_cast<std::size_t>(i)] = -r(i);
    fit.pitch_model_mrad[static_cast<std::size_t>(i)] = data.d(i) + r(i);
  }
  for (Eigen::Index i = 0; i < data.ny; ++i) {
    fit.yaw_residual_mrad[static_cast<std::size_t>(i)] = -r(data.np + i);
    fit.yaw_model_mrad[static_cast<std::size_t>(i)] = data.d(data.np + i) + r(data.np + i);
  }
  fit.pitch_rms_mrad = rms(fit.pitch_residual_mrad);
  fit.yaw_rms_mrad = rms(fit.yaw_residual_mrad);
  fit.max_abs_residual_mrad = r.cwiseAbs().maxCoeff();
  fit.bic = rt::bic(fit.rss, p, n);
  fit.whiteness_p = ljung_box_both(fit.pitch_residual_mrad, fit.yaw_residual_mrad, nullptr);
  return fit;
}

namespace {

struct ModelFrequency {
  std::string name;
  double hz;
};

std::vector<ModelFrequency> model_frequencies(const Rocket& rocket) {
  const TwoBodyModel model(rocket);
  const double spin_hz = std::abs(rocket.spin_rate_rad_s) / (2 * std::numbers::pi);
  std::vector<ModelFrequency> base = {{"spin", spin_hz}};
  int bending = 0;
  for (const Mode& m : model.modes()) {
    if (m.kind == "precession") {
      base.push_back({"precession (ground)", m.inertial_frequency_hz});
    } else {
      ++bending;
      base.push_back({fmt::format("bending {} (ground)", bending), m.inertial_frequency_hz});
      base.push_back({fmt::format("bending {} (body axes)", bending), m.body_frequency_hz});
    }
  }
  std::vector<ModelFrequency> all = base;
  all.push_back({"2 x spin", 2 * spin_hz});
  for (const ModelFrequency& f : base) {
    if (f.name == "spin") continue;
    all.push_back({f.name + " + spin", f.hz + spin_hz});
    if (f.hz > spin_hz) all.push_back({f.name + " - spin", f.hz - spin_hz});
    else all.push_back({"spin - " + f.name, spin_hz - f.hz});
  }
  return all;
}

}  // namespace

ResidualDiagnostics diagnose_residuals(const Rocket& rocket, const FitSamples& samples, const ExtendedFit& fit,
                                       double noise_mrad) {
  ResidualDiagnostics out;
  out.noise_mrad = noise_mrad > 0 ? noise_mrad : fit.noise_mrad;
  const double limit = 3.0 * out.noise_mrad;
  auto scan = [&](const std::string& channel, const ChannelSamples& ch, const std::vector<double>& res) {
    ResidualDiagnostics::Window w;
    bool open = false;
    for (std::size_t i = 0; i < res.size(); ++i) {
      const bool outside = std::abs(res[i]) > limit;
      if (outside && !open) {
        w = {channel, ch.time_ms[i], ch.time_ms[i], 0, 0.0};
        open = true;
      }
      if (outside) {
        w.t_end_ms = ch.time_ms[i];
        w.samples += 1;
        w.max_abs_mrad = std::max(w.max_abs_mrad, std::abs(res[i]));
      }
      if (!outside && open) {
        out.windows.push_back(w);
        open = false;
      }
    }
    if (open) out.windows.push_back(w);
  };
  scan("pitch", samples.pitch, fit.pitch_residual_mrad);
  scan("yaw", samples.yaw, fit.yaw_residual_mrad);

  ljung_box_both(fit.pitch_residual_mrad, fit.yaw_residual_mrad, &out.ljung_box);
  std::vector<double> both = fit.pitch_residual_mrad;
  both.insert(both.end(), fit.yaw_residual_mrad.begin(), fit.yaw_residual_mrad.end());
  out.runs = rt::runs_test(both);
  out.trend_pitch = rt::trend_test(samples.pitch.t_s, fit.pitch_residual_mrad);
  out.trend_yaw = rt::trend_test(samples.yaw.t_s, fit.yaw_residual_mrad);

  const std::vector<ModelFrequency> freqs = model_frequencies(rocket);
  auto lines = [&](const std::string& channel, const ChannelSamples& ch, const std::vector<double>& res) {
    if (ch.t_s.size() < 8) return;
    const double T = ch.t_s.back() - ch.t_s.front();
    double min_dt = std::numeric_limits<double>::infinity();
    for (std::size_t i = 1; i < ch.t_s.size(); ++i) min_dt = std::min(min_dt, ch.t_s[i] - ch.t_s[i - 1]);
    const double f_max = std::min(400.0, 0.5 / min_dt);
    for (const rt::Peak& pk : rt::periodogram_peaks(ch.t_s, res, 1.0 / T, f_max, 3, 2.0 / T)) {
      ResidualDiagnostics::Line line{channel, pk.frequency_hz, pk.power, pk.false_alarm, "unrelated to the model"};
      double best = 1.5 / T;  // within the periodogram's resolution
      for (const ModelFrequency& f : freqs) {
        if (std::abs(f.hz - pk.frequency_hz) < best) {
          best = std::abs(f.hz - pk.frequency_hz);
          line.relation = fmt::format("{} ({:.2f} Hz)", f.name, f.hz);
        }
      }
      out.lines.push_back(line);
    }
  };
  lines("pitch", samples.pitch, fit.pitch_residual_mrad);
  lines("yaw", samples.yaw, fit.yaw_residual_mrad);
  return out;
}

namespace {

// theta of `from` carried over by parameter name into `to`'s layout, new ones neutral.
Eigen::VectorXd carry_over(const ExtendedFit& from, const ExtendedModel& to) {
  Eigen::VectorXd theta(to.num_params());
  for (int i = 0; i < to.num_params(); ++i) {
    const ExtendedParamInfo& info = to.params()[static_cast<std::size_t>(i)];
    const double v = from.value(info.name);
    theta(i) = std::isnan(v) ? info.neutral : v;
  }
  return theta;
}

}  // namespace

DiagnoseResult diagnose(const Rocket& rocket, const FitSamples& samples, const DiagnoseOptions& options) {
  std::vector<Effect> pool = options.candidates;
  if (pool.empty())
    for (const EffectInfo& info : effect_catalog()) pool.push_back(info.effect);

  // The fit's identifiability rule (docs/fitting.md §3): what lever-fit refuses, diagnose refuses.
  check_sampling(TwoBodyModel(rocket), samples);
  DiagnoseResult result;
  const ExtendedModel base_model(rocket, {});
  DiagnoseStep base;
  base.fit = fit_extended(base_model, samples, base_model.neutral_theta(Params::Zero()));
  result.steps.push_back(base);
  result.base_diagnostics = diagnose_residuals(rocket, samples, base.fit);

  std::vector<Effect> current;
  for (int round = 0; round < options.max_effects; ++round) {
    const ExtendedFit& now = result.steps.back().fit;
    std::vector<Effect> untried;
    for (Effect e : pool)
      if (std::find(current.begin(), current.end(), e) == current.end()) untried.push_back(e);
    if (untried.empty()) break;
    // §S: every candidate is tested at significance / (number of candidates) (Bonferroni), so
    // that a clean flight names nothing with probability at least 1 - significance per step.
    const double level = options.significance / static_cast<double>(untried.size());
    std::vector<CandidateTest> tests;
    std::vector<ExtendedFit> fits;
    for (Effect e : untried) {
      std::vector<Effect> trial = current;
      trial.push_back(e);
      const ExtendedModel model(rocket, trial);
      CandidateTest test{e};
      try {
        ExtendedFit f = fit_extended(model, samples, carry_over(now, model));
        const rt::TestResult ft = rt::f_test(now.rss, f.rss, now.p, f.p, f.n);
        test.rss = f.rss;
        test.bic = f.bic;
        test.f_statistic = ft.statistic;
        test.p_value = ft.p_value;
        test.significant = ft.p_value < level && f.bic < now.bic;
        fits.push_back(std::move(f));
      } catch (const FitError&) {
        test.rss = std::numeric_limits<double>::infinity();
        test.bic = std::numeric_limits<double>::infinity();
        fits.emplace_back();
      }
      tests.push_back(test);
    }
    int best = -1;
    for (std::size_t i = 0; i < tests.size(); ++i)
      if (tests[i].significant && (best < 0 || tests[i].bic < tests[static_cast<std::size_t>(best)].bic))
        best = static_cast<int>(i);
    if (best < 0) {
      result.rejected = tests;
      break;
    }
    DiagnoseStep step;
    step.added = tests[static_cast<std::size_t>(best)].effect;
    step.fit = std::move(fits[static_cast<std::size_t>(best)]);
    step.f_statistic = tests[static_cast<std::size_t>(best)].f_statistic;
    step.p_value = tests[static_cast<std::size_t>(best)].p_value;
    step.candidates = tests;
    current.push_back(*step.added);
    result.effects_found.push_back(effect_info(*step.added).name);
    result.steps.push_back(std::move(step));
  }
  result.final_diagnostics = diagnose_residuals(rocket, samples, result.steps.back().fit);

  // Mallaunch under the final model (the seed paper's omega' = C (dTheta_n0, dPsi_n0)).
  const ExtendedFit& last = result.steps.back().fit;
  Rocket final_rocket = rocket;
  if (const double f = last.value("stiffness_factor"); !std::isnan(f)) final_rocket.stiffness_N_m_per_rad *= f;
  if (const double f = last.value("damping_factor"); !std::isnan(f)) final_rocket.damping_N_m_s_per_rad *= f;
  result.c_factor = TwoBodyModel(final_rocket).c_factor();
  const Eigen::Vector2d rates(last.theta(kThetaRateN0), last.theta(kPsiRateN0));
  result.vibration_rate_mrad_s = result.c_factor * rates;
  const double mag = rates.norm();
  if (mag > 0) {
    const Eigen::Vector2d g = rates / mag;
    const Eigen::Matrix2d cov = last.covariance.block<2, 2>(kThetaRateN0, kThetaRateN0);
    result.vibration_rate_sigma_mrad_s = result.c_factor * std::sqrt(g.dot(cov * g));
  }
  if (const double y = last.value("launcher_rate_y_mrad_s"); !std::isnan(y))
    result.other_rate_mrad_s = Eigen::Vector2d(y, last.value("launcher_rate_z_mrad_s"));
  return result;
}

}  // namespace lever
