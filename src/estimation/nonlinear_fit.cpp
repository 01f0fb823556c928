// The output-error fit on the nonlinear simulation (nonlinear_fit.hpp; docs/diagnose.md §M,
// "Large motion").
#include "lever/estimation/nonlinear_fit.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <ceres/ceres.h>
#include <Eigen/Dense>
#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/estimation/linearisation.hpp"
#include "lever/estimation/residual_tests.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/model/nonlinear_sim.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

namespace {

double value_of(const ExtendedModel& model, const Eigen::VectorXd& theta, const char* name, double neutral) {
  const int i = model.index_of(name);
  return i < 0 ? neutral : theta(i);
}

// The instants of both channels in file time, each once, and each sample's row among them.
struct Instants {
  std::vector<double> t;
  std::vector<std::size_t> pitch_row, yaw_row;
};

Instants distinct_instants(const FitSamples& samples) {
  Instants in;
  std::vector<double> all = samples.pitch.t_s;
  all.insert(all.end(), samples.yaw.t_s.begin(), samples.yaw.t_s.end());
  std::vector<std::size_t> order(all.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return all[a] < all[b]; });
  const std::size_t np = samples.pitch.t_s.size();
  in.pitch_row.resize(np);
  in.yaw_row.resize(samples.yaw.t_s.size());
  for (std::size_t k : order) {
    if (in.t.empty() || in.t.back() != all[k]) in.t.push_back(all[k]);
    (k < np ? in.pitch_row[k] : in.yaw_row[k - np]) = in.t.size() - 1;
  }
  return in;
}

// The rocket's effects of theta as lever-sim puts them into the simulation (sim/simulate.cpp),
// in fit units; the same map as linearisation_defect's.
struct RocketEffects {
  Rocket rocket;
  NonlinearOptions options;
};

RocketEffects rocket_effects(const ExtendedModel& model, const Eigen::VectorXd& theta, double rel_tol) {
  const auto value = [&](const char* name, double neutral) { return value_of(model, theta, name, neutral); };
  RocketEffects r{model.rocket(), {}};
  r.rocket.stiffness_N_m_per_rad *= value("stiffness_factor", 1.0);
  r.rocket.damping_N_m_s_per_rad *= value("damping_factor", 1.0);
  NonlinearOptions& o = r.options;
  o.spin_torque_N_m = derive(r.rocket).I_A_kg_m2 * value("spin_accel_rad_s2", 0.0);  // Eq. (2)
  o.launcher_rate_rad_s =
      1e-3 * Eigen::Vector2d(value("launcher_rate_y_mrad_s", 0.0), value("launcher_rate_z_mrad_s", 0.0));
  o.imbalance_rad = 1e-3 * Eigen::Vector2d(value("imbalance_y_mrad", 0.0), value("imbalance_z_mrad", 0.0));
  o.aero_k_N_m_per_rad_s2 = value("aero_k_N_m_per_rad_s2", 0.0);
  o.rel_tol = rel_tol;
  o.abs_tol = 1e-2 * rel_tol;
  return r;
}

}  // namespace

Eigen::Vector2d nonlinear_transverse_rate_mrad_s(const ExtendedModel& model, const Eigen::VectorXd& theta) {
  const RocketEffects r = rocket_effects(model, theta, 1e-8);
  const Params p = 1e-3 * theta.head<kNumParams>();
  const double t0 = 0.0;
  const NonlinearSample s = simulate_nonlinear(r.rocket, p, std::span<const double>(&t0, 1), r.options).front();
  return transverse_rate_mrad_s(s, derive(model.rocket()).I_T_kg_m2);  // as the truth is read
}

void nonlinear_predict(const ExtendedModel& model, const Eigen::VectorXd& theta, const FitSamples& samples,
                       Eigen::VectorXd& pitch_mrad, Eigen::VectorXd& yaw_mrad, double rel_tol) {
  const auto value = [&](const char* name, double neutral) { return value_of(model, theta, name, neutral); };
  const RocketEffects effects = rocket_effects(model, theta, rel_tol);
  const Rocket& rocket = effects.rocket;
  const NonlinearOptions& o = effects.options;
  const Params p = 1e-3 * theta.head<kNumParams>();  // mrad, mrad/s -> rad, rad/s

  // docs/diagnose.md §9 then §8: file time to true time after the true EOG.
  Instants in = distinct_instants(samples);
  const double e = value("clock_scale", 0.0), offset_s = 1e-3 * value("eog_offset_ms", 0.0);
  for (double& t : in.t) t = (1.0 + e) * t + offset_s;
  const std::vector<NonlinearSample> sim = simulate_nonlinear(rocket, p, in.t, o);

  // §11 then §10: the lever's axes, then each channel's gain; then §1, the zero's offset.
  const double skew = 1e-3 * value("axis_skew_mrad", 0.0), g = value("gain_difference", 0.0);
  const double c = std::cos(0.5 * skew), s = std::sin(0.5 * skew);
  const double bias_p = value("bias_pitch_mrad", 0.0), bias_y = value("bias_yaw_mrad", 0.0);
  const auto read_pitch = [&](const NonlinearSample& x) {
    return (1.0 + g) * 1e3 * (c * x.pitch_rad + s * x.yaw_rad) + bias_p;
  };
  const auto read_yaw = [&](const NonlinearSample& x) {
    return (1.0 - g) * 1e3 * (s * x.pitch_rad + c * x.yaw_rad) + bias_y;
  };
  pitch_mrad.resize(static_cast<Eigen::Index>(in.pitch_row.size()));
  yaw_mrad.resize(static_cast<Eigen::Index>(in.yaw_row.size()));
  for (std::size_t i = 0; i < in.pitch_row.size(); ++i) pitch_mrad(static_cast<Eigen::Index>(i)) = read_pitch(sim[in.pitch_row[i]]);
  for (std::size_t i = 0; i < in.yaw_row.size(); ++i) yaw_mrad(static_cast<Eigen::Index>(i)) = read_yaw(sim[in.yaw_row[i]]);
}

namespace {

// Central-difference step of each parameter: the catalog's for the nonlinear ones, 1e-2 in the
// linear ones' units (mrad, mrad/s), never below 1e-6 of the value. The simulation is held to
// 1e-8 relative, ~1e-7 mrad on motions of tens of mrad, so a step changing the prediction by
// 1e-3 mrad or more keeps the difference's own error below 1e-4 of the sensitivity.
double fd_step(const ExtendedModel& model, int i, double x) {
  const ExtendedParamInfo& info = model.params()[static_cast<std::size_t>(i)];
  const double h = i < model.num_linear() ? 1e-2 : std::max(info.fd_step, 1e-4 * std::abs(info.neutral) + 1e-6);
  return std::max(h, 1e-6 * std::abs(x));
}

class OutputErrorCost : public ceres::CostFunction {
 public:
  OutputErrorCost(const ExtendedModel& model, const FitSamples& samples) : model_(model), samples_(samples) {
    np_ = static_cast<Eigen::Index>(samples.pitch.value_mrad.size());
    d_.resize(np_ + static_cast<Eigen::Index>(samples.yaw.value_mrad.size()));
    for (Eigen::Index i = 0; i < np_; ++i) d_(i) = samples.pitch.value_mrad[static_cast<std::size_t>(i)];
    for (Eigen::Index i = np_; i < d_.size(); ++i) d_(i) = samples.yaw.value_mrad[static_cast<std::size_t>(i - np_)];
    set_num_residuals(static_cast<int>(d_.size()));
    mutable_parameter_block_sizes()->push_back(model.num_params());
  }

  // r = model - data, or false when the simulation refuses theta.
  bool residual(const Eigen::VectorXd& theta, Eigen::VectorXd& r) const {
    Eigen::VectorXd p, y;
    try {
      nonlinear_predict(model_, theta, samples_, p, y);
    } catch (const Error&) {  // the simulation refuses theta (ModelError)
      return false;
    }
    r.resize(d_.size());
    r.head(np_) = p;
    r.tail(d_.size() - np_) = y;
    r -= d_;
    return r.allFinite();
  }

  // The simulation's sensitivities at theta, by central differences (2 p simulations).
  bool sensitivities(const Eigen::VectorXd& theta, Eigen::MatrixXd& J) const {
    J.resize(d_.size(), model_.num_params());
    for (int k = 0; k < model_.num_params(); ++k) {
      const double h = fd_step(model_, k, theta(k));
      Eigen::VectorXd up = theta, down = theta, ru, rd;
      up(k) += h;
      down(k) -= h;
      if (!residual(up, ru) || !residual(down, rd)) return false;
      J.col(k) = (ru - rd) / (2.0 * h);
    }
    return true;
  }

  // The chord: the closed form's Jacobian at theta plus the simulation's departure from it at
  // the point where the sensitivities were last taken. Exact there, and the closed form's
  // dependence on theta carried elsewhere; the departure (the defect's Jacobian) changes little
  // over the few steps from the start, so one set of 2 p simulations serves the whole solve.
  void freeze_at(const Eigen::VectorXd& theta) {
    Eigen::MatrixXd J;
    frozen_ = sensitivities(theta, J);
    if (frozen_) departure_ = J - extended_jacobian(model_, samples_, theta);
  }
  bool frozen() const { return frozen_; }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const int n_par = model_.num_params();
    const Eigen::Map<const Eigen::VectorXd> theta(parameters[0], n_par);
    Eigen::VectorXd r;
    if (!residual(theta, r)) return false;
    Eigen::Map<Eigen::VectorXd>(residuals, r.size()) = r;
    if (jacobians == nullptr || jacobians[0] == nullptr) return true;
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(jacobians[0], r.size(), n_par);
    try {
      J = extended_jacobian(model_, samples_, theta) + departure_;
    } catch (const Error&) {  // the simulation refuses theta (ModelError)
      return false;
    }
    return J.allFinite();
  }

  const Eigen::VectorXd& data() const { return d_; }
  Eigen::Index pitch_count() const { return np_; }

 private:
  const ExtendedModel& model_;
  const FitSamples& samples_;
  Eigen::VectorXd d_;
  Eigen::Index np_ = 0;
  bool frozen_ = false;
  Eigen::MatrixXd departure_;
};

double rms(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

}  // namespace

ExtendedFit fit_nonlinear(const ExtendedModel& model, const FitSamples& samples, const Eigen::VectorXd& start) {
  const int p = model.num_params();
  auto* cost = new OutputErrorCost(model, samples);
  const auto n = static_cast<int>(cost->data().size());
  if (n <= p) {
    delete cost;
    throw FitError(fmt::format("{} samples cannot determine the {} parameters of the nonlinear fit", n, p));
  }
  std::vector<double> block(start.data(), start.data() + p);
  ceres::Problem problem;
  problem.AddResidualBlock(cost, nullptr, block.data());  // owns the cost
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = kNonlinearFitIterations;
  // The sigma of a rate is ~1e-3 of its value or more: a relative change of the cost below 1e-10
  // moves no reported digit.
  options.function_tolerance = 1e-10;
  options.parameter_tolerance = 1e-10;
  options.gradient_tolerance = 1e-14;
  options.logging_type = ceres::SILENT;
  options.num_threads = 1;
  // The chord's sensitivities taken afresh at the last iterate, kNonlinearFitRounds times at
  // most, while the solve stops short of convergence (the start far from the minimum).
  bool converged = false;
  Eigen::VectorXd last_step = Eigen::VectorXd::Zero(p);
  for (int round = 0; round < kNonlinearFitRounds && !converged; ++round) {
    const Eigen::VectorXd before = Eigen::Map<const Eigen::VectorXd>(block.data(), p);
    cost->freeze_at(before);
    if (!cost->frozen()) throw FitError("nonlinear output-error fit: the simulation fails at the start");
    ceres::Solver::Summary summary;
    ceres::Solve(options, &problem, &summary);
    if (!summary.IsSolutionUsable()) throw FitError(fmt::format("nonlinear output-error fit: {}", summary.message));
    converged = summary.termination_type == ceres::CONVERGENCE;
    last_step = Eigen::Map<const Eigen::VectorXd>(block.data(), p) - before;
  }

  const Eigen::VectorXd theta = Eigen::Map<const Eigen::VectorXd>(block.data(), p);
  // The covariance from the simulation's own sensitivities at the solution, not the chord's.
  Eigen::VectorXd r;
  Eigen::MatrixXd J;
  if (!cost->residual(theta, r) || !cost->sensitivities(theta, J))
    throw FitError("nonlinear output-error fit: the simulation fails at the solution");

  ExtendedFit fit;
  fit.effects = model.effects();
  fit.params = model.params();
  fit.theta = theta;
  fit.n = n;
  fit.p = p;
  fit.rss = r.squaredNorm();
  fit.noise_mrad = std::sqrt(fit.rss / (n - p));
  fit.covariance = least_squares_covariance(J, fit.noise_mrad);
  // Stopped short of convergence, the minimum may lie about a last round's step away (a chord
  // iteration converges linearly): that step joins the covariance, so that the sigma of a rate
  // knows how far the iterate may be from the minimum where the noise alone would not.
  if (!converged) fit.covariance += last_step * last_step.transpose();
  fit.sigma = fit.covariance.diagonal().cwiseSqrt();
  const Eigen::Index np = cost->pitch_count();
  const Eigen::VectorXd& d = cost->data();
  for (Eigen::Index i = 0; i < n; ++i) {
    std::vector<double>& res = i < np ? fit.pitch_residual_mrad : fit.yaw_residual_mrad;
    std::vector<double>& mod = i < np ? fit.pitch_model_mrad : fit.yaw_model_mrad;
    res.push_back(-r(i));
    mod.push_back(d(i) + r(i));
  }
  fit.pitch_rms_mrad = rms(fit.pitch_residual_mrad);
  fit.yaw_rms_mrad = rms(fit.yaw_residual_mrad);
  fit.max_abs_residual_mrad = r.cwiseAbs().maxCoeff();
  fit.bic = residual_tests::bic(fit.rss, p, n);
  fit.whiteness_p = ljung_box_both(fit.pitch_residual_mrad, fit.yaw_residual_mrad);
  return fit;
}

namespace {

LinearisationDefect difference(const LinearisationDefect& a, const LinearisationDefect& b) {
  LinearisationDefect d = a;
  for (std::size_t i = 0; i < d.pitch_mrad.size(); ++i) d.pitch_mrad[i] -= b.pitch_mrad[i];
  for (std::size_t i = 0; i < d.yaw_mrad.size(); ++i) d.yaw_mrad[i] -= b.yaw_mrad[i];
  return d;
}

}  // namespace

DefectCorrection correct_for_large_motion(const ExtendedModel& model, const ExtendedFit& start,
                                          const FitSamples& samples, int rounds) {
  DefectCorrection out;
  out.fit = start;
  out.step_chi2 = std::numeric_limits<double>::infinity();
  try {
    LinearisationDefect used = linearisation_defect(model, start.theta, samples);
    for (int round = 0; round < rounds; ++round) {
      out.fit = fit_extended(model, without_defect(samples, used), out.fit.theta);
      LinearisationDefect now = linearisation_defect(model, out.fit.theta, samples);
      out.step_chi2 = difference(now, used).chi2(out.fit.noise_mrad);
      used = std::move(now);
    }
  } catch (const Error&) {  // FitError, or ModelError from the simulation
    out.carried = false;
    return out;
  }
  out.carried = out.step_chi2 <= kDefectSettledChi2;
  return out;
}

}  // namespace lever
