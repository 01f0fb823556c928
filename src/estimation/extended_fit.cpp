// The extended fit (extended_fit.hpp); the fitting rules in docs/diagnose.md §F and §G.
#include "lever/estimation/extended_fit.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include <ceres/ceres.h>
#include <Eigen/Dense>
#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/estimation/stats.hpp"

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
    } catch (const Error&) {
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
        } catch (const Error&) {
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



}  // namespace

namespace {

/// The linear parameters' least-squares solution for given nonlinear ones, and its RSS.
double profile_rss(const ExtendedModel& model, const Data& data, const Eigen::VectorXd& nl, Eigen::VectorXd* lin_out) {
  const Eigen::MatrixXd G = stacked_design(model, data, nl);
  const Eigen::VectorXd x = G.colPivHouseholderQr().solve(data.d);
  if (lin_out) *lin_out = x;
  return (G * x - data.d).squaredNorm();
}

/// Each new (still neutral) nonlinear parameter put at the best point of its locating grid,
/// the linear ones solved at every trial: the joint refinement then starts in the right basin.
/// Returns the start in the runner-up basin (the second-lowest local minimum of the grid's
/// profile, the other parameters as located) where one parameter was located and that basin's
/// profile is within kRunnerUpChi2 noise variances of the best's, else nothing.
std::optional<Eigen::VectorXd> locate_new_parameters(const ExtendedModel& model, const Data& data, Eigen::VectorXd& nl) {
  const int nlin = model.num_linear();
  std::optional<Eigen::VectorXd> runner_up;
  int located = 0;
  double best_rss = std::numeric_limits<double>::infinity(), second_rss = best_rss;
  double second_value = 0.0;
  Eigen::Index second_k = -1;
  for (Eigen::Index k = 0; k < nl.size(); ++k) {
    const ExtendedParamInfo& info = model.params()[static_cast<std::size_t>(nlin + k)];
    if (nl(k) != info.neutral) continue;
    ++located;
    // §G: the catalog's locating grid of the parameter (its response is oscillatory, a
    // frequency or a phase, so a local solver from the neutral value could stop in a wrong valley).
    const std::vector<double>& grid = catalog_param(info.name).param().locating_grid;
    std::vector<double> rss(grid.size(), std::numeric_limits<double>::infinity());
    for (std::size_t i = 0; i < grid.size(); ++i) {
      Eigen::VectorXd trial = nl;
      trial(k) = grid[i];
      try {
        rss[i] = profile_rss(model, data, trial, nullptr);
      } catch (const Error&) {
        continue;
      }
    }
    if (grid.empty()) continue;
    const auto best = static_cast<std::size_t>(std::min_element(rss.begin(), rss.end()) - rss.begin());
    if (!std::isfinite(rss[best])) continue;
    // The runner-up: the lowest grid point, other than the best, lower than both neighbours.
    double second = std::numeric_limits<double>::infinity();
    std::size_t second_i = best;
    for (std::size_t i = 0; i < grid.size(); ++i) {
      if (i == best || !std::isfinite(rss[i])) continue;
      const bool low_left = i == 0 || rss[i] <= rss[i - 1];
      const bool low_right = i + 1 == grid.size() || rss[i] <= rss[i + 1];
      if (low_left && low_right && rss[i] < second) second = rss[i], second_i = i;
    }
    nl(k) = grid[best];
    best_rss = rss[best];
    second_rss = second;
    second_value = grid[second_i];
    second_k = k;
  }
  const double dof = static_cast<double>(data.d.size() - model.num_params());
  if (located == 1 && second_k >= 0 && dof > 0.0 && std::isfinite(second_rss) &&
      second_rss - best_rss < kRunnerUpChi2 * best_rss / dof) {
    runner_up = nl;
    (*runner_up)(second_k) = second_value;
  }
  return runner_up;
}

/// Joint refinement of all parameters in Ceres (linear ones with their exact Jacobian,
/// nonlinear ones by central differences), in place.
void refine_jointly(ceres::Problem& problem, ExtendedCost* cost, std::vector<double>& lin_block,
                    std::vector<double>& nl_block) {
  if (!nl_block.empty()) {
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
}

/// Noise, covariance (pseudo-inverse of J'J through the SVD of J), residuals, model values,
/// BIC and whiteness of a fit from its residuals r = model - data and Jacobian J.
void fill_statistics(ExtendedFit& fit, const Data& data, const Eigen::VectorXd& r, const Eigen::MatrixXd& J) {
  const auto n = static_cast<int>(r.size());
  const int p = static_cast<int>(J.cols());
  fit.n = n;
  fit.p = p;
  fit.rss = r.squaredNorm();
  fit.noise_mrad = std::sqrt(fit.rss / (n - p));
  fit.covariance = least_squares_covariance(J, fit.noise_mrad);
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
  fit.pitch_rms_mrad = stats::rms(fit.pitch_residual_mrad);
  fit.yaw_rms_mrad = stats::rms(fit.yaw_residual_mrad);
  fit.max_abs_residual_mrad = r.cwiseAbs().maxCoeff();
  fit.bic = rt::bic(fit.rss, p, n);
  fit.whiteness_p = ljung_box_both(fit.pitch_residual_mrad, fit.yaw_residual_mrad, nullptr);
}

}  // namespace

ExtendedFit fit_extended(const ExtendedModel& model, const FitSamples& samples, const Eigen::VectorXd& start) {
  const Data data = gather(samples);
  const int nlin = model.num_linear(), nnl = model.num_nonlinear(), p = model.num_params();
  const auto n = static_cast<int>(data.d.size());
  if (n <= p) throw FitError(fmt::format("{} samples cannot determine the {} parameters of the extended model", n, p));

  Eigen::VectorXd lin = start.head(nlin), nl = start.tail(nnl);
  const std::optional<Eigen::VectorXd> runner_up = locate_new_parameters(model, data, nl);
  // A refinement from nl: the linear start consistent with it, then Ceres on all parameters.
  const auto refine_from = [&](const Eigen::VectorXd& nl_start, std::vector<double>& lin_block,
                               std::vector<double>& nl_block) {
    Eigen::VectorXd lin_start;
    profile_rss(model, data, nl_start, &lin_start);
    lin_block.assign(lin_start.data(), lin_start.data() + nlin);
    nl_block.assign(nl_start.data(), nl_start.data() + nnl);
    ceres::Problem problem;
    refine_jointly(problem, new ExtendedCost(model, data), lin_block, nl_block);
  };
  std::vector<double> lin_block, nl_block;
  refine_from(nl, lin_block, nl_block);
  ExtendedCost cost_at_solution(model, data);
  const auto rss_of = [&](const std::vector<double>& a, const std::vector<double>& b) {
    Eigen::VectorXd r(n);
    const double* par[2] = {a.data(), b.data()};
    return cost_at_solution.Evaluate(par, r.data(), nullptr) ? r.squaredNorm() : std::numeric_limits<double>::infinity();
  };
  // §G: two basins whose grid profiles are alike (an EOG offset 1.1 ms and its neighbour near
  // 2.6 ms on a GEM 7 record differ by 0.5% there) are both refined; the lower RSS is the fit.
  if (runner_up) {
    std::vector<double> lin2, nl2;
    try {
      refine_from(*runner_up, lin2, nl2);
      if (rss_of(lin2, nl2) < rss_of(lin_block, nl_block)) {
        lin_block = std::move(lin2);
        nl_block = std::move(nl2);
      }
    } catch (const FitError&) {  // that basin's refinement failed: the best grid point's stands
    }
  }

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
  if (!cost_at_solution.Evaluate(par, r.data(), jac)) throw FitError("extended fit: the model cannot be evaluated at the solution");
  Eigen::MatrixXd J(n, p);
  J.leftCols(nlin) = J0;
  if (nnl > 0) J.rightCols(nnl) = J1.leftCols(nnl);
  fill_statistics(fit, data, r, J);
  return fit;
}

namespace {

Eigen::VectorXd carry_over_by_name(const std::vector<ExtendedParamInfo>& from, const Eigen::VectorXd& theta,
                                   const ExtendedModel& to) {
  Eigen::VectorXd out(to.num_params());
  for (int i = 0; i < to.num_params(); ++i) {
    const ExtendedParamInfo& info = to.params()[static_cast<std::size_t>(i)];
    out(i) = info.neutral;
    for (std::size_t j = 0; j < from.size(); ++j)
      if (from[j].name == info.name) out(i) = theta(static_cast<Eigen::Index>(j));
  }
  return out;
}

}  // namespace

Eigen::VectorXd carry_over(const ExtendedFit& from, const ExtendedModel& to) {
  return carry_over_by_name(from.params, from.theta, to);
}

Eigen::VectorXd carry_over(const ExtendedModel& from, const Eigen::VectorXd& theta, const ExtendedModel& to) {
  return carry_over_by_name(from.params(), theta, to);
}

Eigen::MatrixXd extended_jacobian(const ExtendedModel& model, const FitSamples& samples, const Eigen::VectorXd& theta) {
  const auto np = static_cast<Eigen::Index>(samples.pitch.size());
  const auto ny = static_cast<Eigen::Index>(samples.yaw.size());
  const int nlin = model.num_linear(), p = model.num_params();
  Eigen::MatrixXd J(np + ny, p);
  Eigen::MatrixXd gp, gy;
  model.design(theta.tail(model.num_nonlinear()), samples.pitch.t_s, samples.yaw.t_s, gp, gy);
  J.topLeftCorner(np, nlin) = gp;
  J.bottomLeftCorner(ny, nlin) = gy;
  Eigen::VectorXd up_p, up_y, down_p, down_y;
  for (int k = nlin; k < p; ++k) {
    const double h = model.params()[static_cast<std::size_t>(k)].fd_step;
    Eigen::VectorXd up = theta, down = theta;
    up(k) += h;
    down(k) -= h;
    model.predict(up, samples.pitch.t_s, samples.yaw.t_s, up_p, up_y);
    model.predict(down, samples.pitch.t_s, samples.yaw.t_s, down_p, down_y);
    J.col(k).head(np) = (up_p - down_p) / (2.0 * h);
    J.col(k).tail(ny) = (up_y - down_y) / (2.0 * h);
  }
  return J;
}

double ljung_box_both(const std::vector<double>& rp, const std::vector<double>& ry, rt::TestResult* out) {
  const rt::TestResult a = rt::ljung_box(rp, rt::default_lags(rp.size()));
  const rt::TestResult b = rt::ljung_box(ry, rt::default_lags(ry.size()));
  rt::TestResult both;
  both.statistic = a.statistic + b.statistic;
  both.dof = a.dof + b.dof;
  both.p_value = stats::chi2_sf(both.statistic, both.dof);
  if (out) *out = both;
  return both.p_value;
}

Eigen::MatrixXd least_squares_covariance(const Eigen::MatrixXd& J, double noise_mrad) {
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinV);
  const Eigen::VectorXd sv = svd.singularValues();
  Eigen::VectorXd inv2(sv.size());
  for (Eigen::Index i = 0; i < sv.size(); ++i) inv2(i) = sv(i) > sv(0) * 1e-12 ? 1.0 / (sv(i) * sv(i)) : 0.0;
  return noise_mrad * noise_mrad * svd.matrixV() * inv2.asDiagonal() * svd.matrixV().transpose();
}

}  // namespace lever
