// The pooled least-squares problem in Ceres (docs/pool.md §2): one residual block per flight
// with two parameter blocks, the flight's six EOG parameters and the shared factors; prior
// terms from the tolerances; DENSE_SCHUR with the flights in the first elimination group, so
// that Ceres reduces the problem to the K x K system of the shared factors.
#include <cmath>
#include <memory>

#include <ceres/ceres.h>

#include "lever/errors.hpp"
#include "lever/model/rocket_factors.hpp"
#include "lever/model/two_body.hpp"
#include "pool_detail.hpp"

namespace lever::pool_detail {

Rocket rocket_at(const Rocket& rocket, const std::vector<int>& share, const Eigen::VectorXd& factors) {
  Rocket r = rocket;
  for (std::size_t k = 0; k < share.size(); ++k) r = scale_rocket_factor(r, share[k], factors(static_cast<Eigen::Index>(k)));
  return r;
}

std::vector<Linearisation> linearise(const Rocket& rocket, const std::vector<int>& share, const Eigen::VectorXd& factors,
                                     const std::vector<FlightData>& flights) {
  const TwoBodyModel base(rocket_at(rocket, share, factors));
  std::vector<TwoBodyModel> up, down;
  for (std::size_t k = 0; k < share.size(); ++k) {
    Eigen::VectorXd f = factors;
    f(static_cast<Eigen::Index>(k)) += kFactorStep;
    up.emplace_back(rocket_at(rocket, share, f));
    f(static_cast<Eigen::Index>(k)) -= 2.0 * kFactorStep;
    down.emplace_back(rocket_at(rocket, share, f));
  }
  std::vector<Linearisation> out(flights.size());
  for (std::size_t i = 0; i < flights.size(); ++i) {
    out[i].A0 = stacked_influence(base, flights[i].samples);
    for (std::size_t k = 0; k < share.size(); ++k) {
      out[i].B.push_back((stacked_influence(up[k], flights[i].samples) - stacked_influence(down[k], flights[i].samples)) /
                         (2.0 * kFactorStep));
    }
  }
  return out;
}

namespace {

/// r = w (model - y) with model = (A0 + sum_k (F_k - f_ref_k) B_k) p; blocks {p (6), F (K)}.
class FlightCost final : public ceres::CostFunction {
 public:
  FlightCost(const FlightData& d, const Linearisation& lin, const Eigen::VectorXd& f_ref)
      : d_(d), lin_(lin), f_ref_(f_ref) {
    set_num_residuals(static_cast<int>(d.y.size()));
    mutable_parameter_block_sizes()->push_back(kNumParams);
    mutable_parameter_block_sizes()->push_back(static_cast<int>(f_ref.size()));
  }
  bool Evaluate(double const* const* x, double* residual, double** jacobian) const override {
    const Eigen::Map<const Params> p(x[0]);
    const auto K = f_ref_.size();
    const Eigen::Index n = d_.y.size();
    Eigen::MatrixXd a = lin_.A0;
    for (Eigen::Index k = 0; k < K; ++k) a += (x[1][k] - f_ref_(k)) * lin_.B[static_cast<std::size_t>(k)];
    Eigen::Map<Eigen::VectorXd>(residual, n) = d_.w.cwiseProduct(a * p - d_.y);
    if (jacobian == nullptr) return true;
    if (jacobian[0] != nullptr) {  // row-major n x 6
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, kNumParams, Eigen::RowMajor>>(jacobian[0], n, kNumParams) =
          d_.w.asDiagonal() * a;
    }
    if (jacobian[1] != nullptr) {  // row-major n x K
      for (Eigen::Index k = 0; k < K; ++k) {
        const Eigen::VectorXd col = d_.w.cwiseProduct(lin_.B[static_cast<std::size_t>(k)] * p);
        for (Eigen::Index i = 0; i < n; ++i) jacobian[1][i * K + k] = col(i);
      }
    }
    return true;
  }

 private:
  const FlightData& d_;
  const Linearisation& lin_;
  const Eigen::VectorXd& f_ref_;
};

/// One sample of a flight: r = w (a p - y), a = A0 row + sum_k (F_k - f_ref_k) B_k row.
class RowCost final : public ceres::CostFunction {
 public:
  RowCost(const FlightData& d, const Linearisation& lin, const Eigen::VectorXd& f_ref, Eigen::Index row)
      : d_(d), lin_(lin), f_ref_(f_ref), row_(row) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->push_back(kNumParams);
    mutable_parameter_block_sizes()->push_back(static_cast<int>(f_ref.size()));
  }
  bool Evaluate(double const* const* x, double* residual, double** jacobian) const override {
    const Eigen::Map<const Params> p(x[0]);
    const auto K = f_ref_.size();
    Eigen::Matrix<double, 1, kNumParams> a = lin_.A0.row(row_);
    for (Eigen::Index k = 0; k < K; ++k) a += (x[1][k] - f_ref_(k)) * lin_.B[static_cast<std::size_t>(k)].row(row_);
    const double w = d_.w(row_);
    residual[0] = w * (a.dot(p) - d_.y(row_));
    if (jacobian == nullptr) return true;
    if (jacobian[0] != nullptr)
      for (int j = 0; j < kNumParams; ++j) jacobian[0][j] = w * a(j);
    if (jacobian[1] != nullptr)
      for (Eigen::Index k = 0; k < K; ++k) jacobian[1][k] = w * lin_.B[static_cast<std::size_t>(k)].row(row_).dot(p);
    return true;
  }

 private:
  const FlightData& d_;
  const Linearisation& lin_;
  const Eigen::VectorXd& f_ref_;
  Eigen::Index row_;
};

/// The loss of one sample with weight w: the scale S mrad in whitened units (S w).
ceres::LossFunction* make_loss(const LossSpec& spec, double w) {
  switch (spec.kind) {
    case LossKind::kHuber: return new ceres::HuberLoss(spec.scale_mrad * w);
    case LossKind::kCauchy: return new ceres::CauchyLoss(spec.scale_mrad * w);
    case LossKind::kSquared: break;
  }
  return nullptr;
}

/// (F_k - 1) / s_k for the factors with a tolerance s_k > 0 (0 otherwise).
class PriorCost final : public ceres::CostFunction {
 public:
  explicit PriorCost(const Eigen::VectorXd& sigma) : sigma_(sigma) {
    set_num_residuals(static_cast<int>(sigma.size()));
    mutable_parameter_block_sizes()->push_back(static_cast<int>(sigma.size()));
  }
  bool Evaluate(double const* const* x, double* residual, double** jacobian) const override {
    const auto K = sigma_.size();
    for (Eigen::Index k = 0; k < K; ++k) {
      const double s = sigma_(k);
      residual[k] = s > 0.0 ? (x[0][k] - 1.0) / s : 0.0;
      if (jacobian != nullptr && jacobian[0] != nullptr) {
        for (Eigen::Index j = 0; j < K; ++j) jacobian[0][k * K + j] = (j == k && s > 0.0) ? 1.0 / s : 0.0;
      }
    }
    return true;
  }

 private:
  Eigen::VectorXd sigma_;
};

}  // namespace

Eigen::VectorXd solve_linearised(std::vector<FlightData>& flights, const std::vector<Linearisation>& lin,
                                 const Eigen::VectorXd& f_ref, const Eigen::VectorXd& prior_sigma,
                                 const std::array<bool, kNumParams>& fixed, const LossSpec& loss, int threads,
                                 int& iterations) {
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  Eigen::VectorXd f = f_ref;
  std::vector<int> held;
  for (int j = 0; j < kNumParams; ++j)
    if (fixed[static_cast<std::size_t>(j)]) held.push_back(j);
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (std::size_t i = 0; i < flights.size(); ++i) {
    double* p = flights[i].p.data();
    if (loss.kind == LossKind::kSquared) {
      problem.AddResidualBlock(new FlightCost(flights[i], lin[i], f_ref), nullptr, p, f.data());
    } else {
      for (Eigen::Index row = 0; row < flights[i].y.size(); ++row) {
        problem.AddResidualBlock(new RowCost(flights[i], lin[i], f_ref, row), make_loss(loss, flights[i].w(row)), p,
                                 f.data());
      }
    }
    if (!held.empty()) problem.SetManifold(p, new ceres::SubsetManifold(kNumParams, held));
    ordering->AddElementToGroup(p, 0);  // the flights: eliminated first
  }
  if ((prior_sigma.array() > 0.0).any()) problem.AddResidualBlock(new PriorCost(prior_sigma), nullptr, f.data());
  ordering->AddElementToGroup(f.data(), 1);

  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_SCHUR;
  options.linear_solver_ordering = ordering;
  options.num_threads = threads;
  options.max_num_iterations = 50;
  options.function_tolerance = 1e-14;
  options.gradient_tolerance = 1e-16;
  options.parameter_tolerance = 1e-12;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  iterations += static_cast<int>(summary.iterations.size());
  if (!summary.IsSolutionUsable()) throw FitError("pool: the pooled solve failed: " + summary.message);
  return f;
}

Eigen::VectorXd robust_row_factors(const FlightData& d, const Linearisation& lin, const LossSpec& loss) {
  Eigen::VectorXd out = Eigen::VectorXd::Ones(d.y.size());
  if (loss.kind == LossKind::kSquared) return out;
  const Eigen::VectorXd r = d.w.cwiseProduct(lin.A0 * d.p - d.y);
  for (Eigen::Index i = 0; i < r.size(); ++i) {
    const std::unique_ptr<ceres::LossFunction> rho(make_loss(loss, d.w(i)));
    double v[3];
    rho->Evaluate(r(i) * r(i), v);
    out(i) = std::sqrt(v[1]);
  }
  return out;
}

}  // namespace lever::pool_detail
