// The pooled least-squares problem in Ceres (docs/pool.md §2): one residual block per flight
// with two parameter blocks, the flight's six EOG parameters and the shared factors; prior
// terms from the tolerances; DENSE_SCHUR with the flights in the first elimination group, so
// that Ceres reduces the problem to the K x K system of the shared factors.
#include <cmath>
#include <memory>
#include <optional>
#include <utility>

#include <ceres/ceres.h>

#include "lever/errors.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/rocket_factors.hpp"
#include "lever/model/two_body.hpp"
#include "pool_detail.hpp"

namespace lever::pool_detail {

Rocket rocket_at(const Rocket& rocket, const std::vector<int>& share, const Eigen::VectorXd& factors) {
  Rocket r = rocket;
  for (std::size_t k = 0; k < share.size(); ++k) r = scale_rocket_factor(r, share[k], factors(static_cast<Eigen::Index>(k)));
  return r;
}

namespace {

/// The model of a flight at one set of factors: the closed form of the six and, with per-flight
/// effects, the extended model whose linear columns after the six are theirs.
struct FactorModel {
  TwoBodyModel base;
  std::optional<ExtendedModel> extended;
  FactorModel(const Rocket& rocket, const std::vector<Effect>& per_flight)
      : base(rocket), extended(per_flight.empty() ? std::nullopt : std::optional<ExtendedModel>(std::in_place, rocket, per_flight)) {}

  /// Rows pitch then yaw (stacked_influence's order); columns the six, then the effects'.
  Eigen::MatrixXd influence(const FitSamples& samples) const {
    const Eigen::MatrixXd six = stacked_influence(base, samples);
    if (!extended) return six;
    // Every per-flight effect is linear (pool.cpp refuses the others): no nonlinear parameter.
    Eigen::MatrixXd gp, gy;
    extended->design(Eigen::VectorXd(), samples.pitch.t_s, samples.yaw.t_s, gp, gy);
    const Eigen::Index m = extended->num_linear() - kNumParams, np = gp.rows(), ny = gy.rows();
    Eigen::MatrixXd a(six.rows(), kNumParams + m);
    a.leftCols<kNumParams>() = six;  // the same columns as without effects, to the bit
    a.block(0, kNumParams, np, m) = gp.rightCols(m);
    a.block(np, kNumParams, ny, m) = gy.rightCols(m);
    return a;
  }
};

}  // namespace

std::vector<int> free_columns(const std::array<bool, kNumParams>& fixed, Eigen::Index size) {
  std::vector<int> free;
  for (int j = 0; j < static_cast<int>(size); ++j)
    if (j >= kNumParams || !fixed[static_cast<std::size_t>(j)]) free.push_back(j);
  return free;
}

std::vector<Linearisation> linearise(const Rocket& rocket, const std::vector<int>& share, const Eigen::VectorXd& factors,
                                     const std::vector<FlightData>& flights, const std::vector<Effect>& per_flight) {
  // The effects' columns are differenced with the six: launcher_rate's and dynamic_imbalance's
  // responses go through the rocket's dynamics (sensor_bias's columns give exact zeros).
  const FactorModel base(rocket_at(rocket, share, factors), per_flight);
  std::vector<FactorModel> up, down;
  for (std::size_t k = 0; k < share.size(); ++k) {
    Eigen::VectorXd f = factors;
    f(static_cast<Eigen::Index>(k)) += kFactorStep;
    up.emplace_back(rocket_at(rocket, share, f), per_flight);
    f(static_cast<Eigen::Index>(k)) -= 2.0 * kFactorStep;
    down.emplace_back(rocket_at(rocket, share, f), per_flight);
  }
  std::vector<Linearisation> out(flights.size());
  for (std::size_t i = 0; i < flights.size(); ++i) {
    out[i].A0 = base.influence(flights[i].samples);
    for (std::size_t k = 0; k < share.size(); ++k) {
      out[i].B.push_back((up[k].influence(flights[i].samples) - down[k].influence(flights[i].samples)) /
                         (2.0 * kFactorStep));
    }
  }
  return out;
}

namespace {

/// Rows [first, first + n) of a flight: r = w (model - y) with model = (A0 + sum_k (F_k - f_ref_k)
/// B_k) p; blocks {p (6 + m), F (K)}. The whole flight is one block under squared loss; a
/// robust loss is applied per sample, so each sample is then a block of its own.
class FlightRowsCost final : public ceres::CostFunction {
 public:
  FlightRowsCost(const FlightData& d, const Linearisation& lin, const Eigen::VectorXd& f_ref, Eigen::Index first,
                 Eigen::Index n)
      : d_(d), lin_(lin), f_ref_(f_ref), first_(first), n_(n) {
    set_num_residuals(static_cast<int>(n));
    mutable_parameter_block_sizes()->push_back(static_cast<int>(d.p.size()));
    mutable_parameter_block_sizes()->push_back(static_cast<int>(f_ref.size()));
  }
  bool Evaluate(double const* const* x, double* residual, double** jacobian) const override {
    const Eigen::Index P = d_.p.size();
    const Eigen::Map<const Eigen::VectorXd> p(x[0], P);
    const auto K = f_ref_.size();
    const auto w = d_.w.segment(first_, n_);
    const auto B = [&](Eigen::Index k) { return lin_.B[static_cast<std::size_t>(k)].middleRows(first_, n_); };
    Eigen::MatrixXd a = lin_.A0.middleRows(first_, n_);
    for (Eigen::Index k = 0; k < K; ++k) a += (x[1][k] - f_ref_(k)) * B(k);
    Eigen::Map<Eigen::VectorXd>(residual, n_) = w.cwiseProduct(a * p - d_.y.segment(first_, n_));
    if (jacobian == nullptr) return true;
    if (jacobian[0] != nullptr) {  // row-major n x P
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(jacobian[0], n_, P) =
          w.asDiagonal() * a;
    }
    if (jacobian[1] != nullptr) {  // row-major n x K
      for (Eigen::Index k = 0; k < K; ++k) {
        const Eigen::VectorXd col = w.cwiseProduct(B(k) * p);
        for (Eigen::Index i = 0; i < n_; ++i) jacobian[1][i * K + k] = col(i);
      }
    }
    return true;
  }

 private:
  const FlightData& d_;
  const Linearisation& lin_;
  const Eigen::VectorXd& f_ref_;
  Eigen::Index first_, n_;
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
  // Every flight's parameters in one buffer, in flight order: Ceres orders the blocks of an
  // elimination group by their addresses, and each flight's own heap vector would make that
  // order (and the last bits of the Schur sums) change from run to run.
  std::vector<Eigen::Index> start(flights.size() + 1, 0);
  for (std::size_t i = 0; i < flights.size(); ++i) start[i + 1] = start[i] + flights[i].p.size();
  Eigen::VectorXd blocks(start.back());
  for (std::size_t i = 0; i < flights.size(); ++i) blocks.segment(start[i], flights[i].p.size()) = flights[i].p;
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (std::size_t i = 0; i < flights.size(); ++i) {
    double* p = blocks.data() + start[i];
    if (loss.kind == LossKind::kSquared) {
      problem.AddResidualBlock(new FlightRowsCost(flights[i], lin[i], f_ref, 0, flights[i].y.size()), nullptr, p, f.data());
    } else {
      for (Eigen::Index row = 0; row < flights[i].y.size(); ++row) {
        problem.AddResidualBlock(new FlightRowsCost(flights[i], lin[i], f_ref, row, 1), make_loss(loss, flights[i].w(row)), p,
                                 f.data());
      }
    }
    if (!held.empty()) problem.SetManifold(p, new ceres::SubsetManifold(static_cast<int>(flights[i].p.size()), held));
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
  for (std::size_t i = 0; i < flights.size(); ++i) flights[i].p = blocks.segment(start[i], flights[i].p.size());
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
