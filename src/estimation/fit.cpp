// Least-squares fit of the two-body influence functions (docs/fitting.md).
//
// Rows of the problem: pitch samples first, then yaw, each with residual (model - data) /
// sigma_channel and the analytic Jacobian h_i / sigma_channel, h_i the precomputed influence
// row; Ceres sees them in residual blocks of 64 rows (squared loss) or one (robust losses).
// The model is linear in the six parameters, so each pass is one QR of the whitened,
// column-scaled N x 6 Jacobian: the linear solution (Ceres' start, which it confirms), the
// rank test, the leverages and the covariance all come from it. Parameters in display units
// (mrad, mrad/s), which are well scaled for the solver. The inputs (samples, --loss and --fix
// texts, check_sampling) are in fit_inputs.cpp.
#include "lever/estimation/fit.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <numbers>
#include <numeric>
#include <stdexcept>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "lever/errors.hpp"
#include "lever/estimation/stats.hpp"

namespace lever {

namespace {
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, kNumParams, Eigen::RowMajor>;

/// Influence rows of the samples into H (N x 6, pitch rows then yaw rows), evaluated once per
/// distinct instant of the merged channels (both are sorted) and copied to every sample at that
/// instant. The instants go through the model in chunks, so that no N x 6 temporary is made
/// beside H (a 10^5-sample record used to hold three more copies of it).
void stack_influence_rows(const TwoBodyModel& model, const FitSamples& samples, RowMatrix& H) {
  const std::size_t np = samples.pitch.size(), ny = samples.yaw.size();
  H.resize(static_cast<Eigen::Index>(np + ny), kNumParams);
  constexpr std::size_t kChunk = 256;
  struct Copy {
    Eigen::Index row, slot;  // H row, instant within the chunk
    bool yaw;
  };
  std::vector<double> t;
  std::vector<Copy> copies;
  t.reserve(kChunk);
  copies.reserve(2 * kChunk);
  Eigen::MatrixXd hp(static_cast<Eigen::Index>(kChunk), kNumParams), hy(hp.rows(), kNumParams);
  const auto flush = [&] {
    if (t.empty()) return;
    const auto m = static_cast<Eigen::Index>(t.size());
    model.influence(t, hp.topRows(m), hy.topRows(m));
    for (const Copy& c : copies) H.row(c.row) = (c.yaw ? hy : hp).row(c.slot);
    t.clear();
    copies.clear();
  };
  std::size_t i = 0, k = 0;
  while (i < np || k < ny) {
    const double tp = i < np ? samples.pitch.t_s[i] : std::numeric_limits<double>::infinity();
    const double ty = k < ny ? samples.yaw.t_s[k] : std::numeric_limits<double>::infinity();
    const double tn = std::min(tp, ty);
    if (t.empty() || t.back() != tn) {
      if (t.size() == kChunk) flush();  // only before a new instant: equal times share a chunk
      t.push_back(tn);
    }
    const auto slot = static_cast<Eigen::Index>(t.size() - 1);
    if (tp == tn) copies.push_back({static_cast<Eigen::Index>(i++), slot, false});
    if (ty == tn) copies.push_back({static_cast<Eigen::Index>(np + k++), slot, true});
  }
  flush();
}
}  // namespace

Eigen::MatrixXd stacked_influence(const TwoBodyModel& model, const FitSamples& samples) {
  RowMatrix H;
  stack_influence_rows(model, samples, H);
  return H;
}

void model_curves(const TwoBodyModel& model, const Params& value, const std::vector<double>& t_s,
                  std::vector<double>& pitch_mrad, std::vector<double>& yaw_mrad) {
  const auto n = static_cast<Eigen::Index>(t_s.size());
  Eigen::MatrixXd hp(n, kNumParams), hy(n, kNumParams);
  model.influence(t_s, hp, hy);
  const Eigen::VectorXd p = hp * value, y = hy * value;
  pitch_mrad.assign(p.data(), p.data() + n);
  yaw_mrad.assign(y.data(), y.data() + n);
}


namespace {

/// The stacked problem: rows 0..np-1 pitch, np..N-1 yaw.
struct Stacked {
  RowMatrix H;          // influence rows (display units in, mrad out)
  Eigen::VectorXd y;    // data, mrad
  int np = 0, ny = 0;
  int N() const { return np + ny; }
};

/// The whitening and column scaling of one pass (docs/fitting.md §1). The solver, the rank
/// test, the leverages and the covariance all see S = W H C^-1, S_ij = H_ij f_j with
/// f_j = 1 / (sigma c_j) for the row's channel and c_j the norm of the whitened column j: mrad
/// and mrad/s are already well scaled for the GEM 8 records, but a short window or a single
/// channel can leave columns differing by orders of magnitude, and the rank test and the
/// covariance should judge the shape of the columns, not their size.
struct Scaling {
  double sp = 1.0, sy = 1.0;                        // channel sigmas, mrad
  Params norm = Params::Zero();                     // of the whitened column (0: no information)
  Params c = Params::Ones();                        // column scale: the norm, 1 for a zero column
  Params fp = Params::Ones(), fy = Params::Ones();  // f_j of the pitch rows and of the yaw rows
  const double* f(int row, int np) const { return row < np ? fp.data() : fy.data(); }
  double w(int row, int np) const { return row < np ? 1.0 / sp : 1.0 / sy; }  // whitening weight
};

Scaling make_scaling(const Stacked& st, double sp, double sy) {
  Scaling sc;
  sc.sp = sp;
  sc.sy = sy;
  Params s2 = Params::Zero();
  for (int i = 0; i < st.N(); ++i) {
    const double w = sc.w(i, st.np);
    for (int j = 0; j < kNumParams; ++j) {
      const double v = st.H(i, j) * w;
      s2(j) += v * v;
    }
  }
  for (int j = 0; j < kNumParams; ++j) {
    sc.norm(j) = std::sqrt(s2(j));
    sc.c(j) = s2(j) > 0.0 ? sc.norm(j) : 1.0;
    sc.fp(j) = 1.0 / (sp * sc.c(j));
    sc.fy(j) = 1.0 / (sy * sc.c(j));
  }
  return sc;
}

/// The scaled free columns S_free (N x nf), each row times row_factor(i) when given (the
/// robust loss's sqrt(rho'), as Ceres applies it to the Jacobian).
Eigen::MatrixXd scaled_columns(const Stacked& st, const Scaling& sc, const std::vector<int>& free,
                               const Eigen::VectorXd* row_factor = nullptr) {
  Eigen::MatrixXd S(st.N(), static_cast<Eigen::Index>(free.size()));
  for (int i = 0; i < st.N(); ++i) {
    const double* f = sc.f(i, st.np);
    for (std::size_t k = 0; k < free.size(); ++k) {
      const double v = st.H(i, free[k]) * f[free[k]];
      S(i, static_cast<Eigen::Index>(k)) = row_factor != nullptr ? v * (*row_factor)(i) : v;
    }
  }
  return S;
}

// At most 6 x 6, on the stack: the small matrices of every pass (no heap, unrolled loops).
using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kNumParams, kNumParams>;
using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kNumParams, 1>;

/// The QR S_free P = Q R of one pass's scaled free columns, and what is read off it instead of
/// a decomposition each (docs/fitting.md §1-2): the singular values of R (those of S) for the
/// rank test and the condition number, Q' rhs for the linear solution, R and P for the
/// leverages and the covariance (J'WJ)^-1 = C^-1 P (R'R)^-1 P' C^-1.
struct DesignQR {
  Small R;  // nf x nf, upper triangular
  Eigen::PermutationMatrix<Eigen::Dynamic, kNumParams> P;
  SmallVector sv;      // singular values of R, decreasing
  SmallVector qt_rhs;  // the first nf entries of Q' rhs, when a rhs was given
  Eigen::MatrixXd right_singular_vectors() const {  // of S: P V_R (only for the rank test's message)
    return P * Eigen::JacobiSVD<Small>(R, Eigen::ComputeFullV).matrixV();
  }
};

/// Singular values of the nf x nf upper-triangular R, decreasing. Where R is well conditioned
/// they are the square roots of the eigenvalues of R'R, a third of the cost of the Jacobi SVD
/// (two of them per fit): a backward-stable eigen solver gets the smallest eigenvalue to about
/// eps times the condition number of R'R relative, so below 1e5 it agrees with the SVD's to
/// ~1e-11 (GEM 8: 1.6e3); beyond, and always near the rank test's 1e12, the SVD decides.
SmallVector singular_values(const Small& R) {
  const Eigen::Index nf = R.rows();
  const Small gram = (R.transpose() * R).eval();
  const Eigen::SelfAdjointEigenSolver<Small> eig(gram, Eigen::EigenvaluesOnly);
  if (eig.info() == Eigen::Success) {
    const SmallVector ev = eig.eigenvalues();  // increasing
    if (ev(0) > 1e-5 * ev(nf - 1)) {
      SmallVector sv(nf);
      for (Eigen::Index k = 0; k < nf; ++k) sv(k) = std::sqrt(ev(nf - 1 - k));
      return sv;
    }
  }
  return Eigen::JacobiSVD<Small>(R).singularValues();
}

/// Decomposes S in place (no second N x nf copy); needs N >= nf >= 1.
DesignQR decompose(Eigen::MatrixXd S, const Eigen::VectorXd* rhs) {
  DesignQR d;
  const Eigen::Index nf = S.cols();
  const Eigen::ColPivHouseholderQR<Eigen::Ref<Eigen::MatrixXd>> qr(S);
  d.R = qr.matrixR().topLeftCorner(nf, nf).triangularView<Eigen::Upper>();
  d.P = qr.colsPermutation();
  if (rhs != nullptr) d.qt_rhs = (qr.householderQ().adjoint() * *rhs).head(nf);
  d.sv = singular_values(d.R);
  return d;
}

/// (J'WJ)^-1 in display units from a QR of the scaled free Jacobian, fixed rows and columns
/// exactly zero. Refused, as ceres::Covariance refuses it (min_reciprocal_condition_number
/// 1e-16 on J'J), when a singular value of S is below 1e-8 of the largest.
Matrix6 covariance_from(const DesignQR& d, const Scaling& sc, const std::vector<int>& free) {
  if (d.sv(d.sv.size() - 1) < 1e-8 * d.sv(0)) {
    throw FitError("the covariance could not be computed (the problem is rank-deficient)");
  }
  const auto nf = static_cast<Eigen::Index>(free.size());
  const Small Rinv = d.R.triangularView<Eigen::Upper>().solve(Small::Identity(nf, nf));
  const Small cz = d.P * (Rinv * Rinv.transpose()) * d.P.transpose();  // of z = C x
  Matrix6 cov = Matrix6::Zero();
  for (Eigen::Index a = 0; a < nf; ++a) {
    for (Eigen::Index b = 0; b < nf; ++b) {
      const int ja = free[static_cast<std::size_t>(a)], jb = free[static_cast<std::size_t>(b)];
      cov(ja, jb) = cz(a, b) / (sc.c(ja) * sc.c(jb));
    }
  }
  return 0.5 * (cov + cov.transpose());
}

/// One pass's weights and decomposition (docs/fitting.md §1): the scaling, the QR, the
/// weighted linear least-squares solution (the exact minimiser for the squared loss, fixed
/// parameters at x0) and the leverages (diagonal of the hat matrix, rows of Q = S P R^-1).
struct Design {
  Scaling sc;
  DesignQR qr;                 // empty when every parameter is fixed
  Params x_linear = Params::Zero();
  Eigen::VectorXd leverage;
  double condition_number() const {  // of the scaled J'J
    if (qr.sv.size() == 0) return 1.0;
    const double r = qr.sv(0) / qr.sv(qr.sv.size() - 1);
    return qr.sv(qr.sv.size() - 1) > 0.0 ? r * r : std::numeric_limits<double>::infinity();
  }
};

/// Leverages h_i = |q_i|^2, q_i = (S P)_i R^-1 the rows of the thin Q. With R^-1 formed once
/// (6 x 6) each row is a triangular matrix-vector product, not a chain of divisions.
Eigen::VectorXd leverages(const Stacked& st, const Scaling& sc, const std::vector<int>& free, const DesignQR& d) {
  const auto nf = static_cast<int>(free.size());
  const Small Rinv = d.R.triangularView<Eigen::Upper>().solve(Small::Identity(nf, nf));
  std::array<int, kNumParams> col{};  // parameter of column k of S P
  for (int k = 0; k < nf; ++k) col[static_cast<std::size_t>(k)] = free[static_cast<std::size_t>(d.P.indices()(k))];
  Eigen::VectorXd lev(st.N());
  std::array<double, kNumParams> sp{};
  for (int i = 0; i < st.N(); ++i) {
    const double* f = sc.f(i, st.np);
    const double* h = st.H.row(i).data();
    for (int k = 0; k < nf; ++k) {
      const int j = col[static_cast<std::size_t>(k)];
      sp[static_cast<std::size_t>(k)] = h[j] * f[j];
    }
    double sum = 0.0;
    for (int k = 0; k < nf; ++k) {
      double q = 0.0;
      for (int l = 0; l <= k; ++l) q += sp[static_cast<std::size_t>(l)] * Rinv(l, k);
      sum += q * q;
    }
    lev(i) = sum;
  }
  return lev;
}

Design make_design(const Stacked& st, double sp, double sy, const std::vector<int>& free, const Params& x0) {
  Design d;
  d.sc = make_scaling(st, sp, sy);
  d.x_linear = x0;
  if (free.empty() || st.N() < static_cast<int>(free.size())) {
    d.leverage = Eigen::VectorXd::Zero(st.N());
    return d;
  }
  Eigen::VectorXd rhs(st.N());  // whitened data minus the fixed parameters' part
  for (int i = 0; i < st.N(); ++i) rhs(i) = (st.y(i) - st.H.row(i).dot(x0)) * d.sc.w(i, st.np);
  d.qr = decompose(scaled_columns(st, d.sc, free), &rhs);
  const SmallVector z = d.qr.P * d.qr.R.triangularView<Eigen::Upper>().solve(d.qr.qt_rhs);
  for (std::size_t k = 0; k < free.size(); ++k) d.x_linear(free[k]) += z(static_cast<Eigen::Index>(k)) / d.sc.c(free[k]);
  d.leverage = leverages(st, d.sc, free, d.qr);
  return d;
}

/// Consecutive whitened, column-scaled rows r_i = s_i . z - w y_i with Jacobian s_i,
/// s_ij = H_ij f_j, read in place from the influence rows (no copy per sample, and no whitened
/// copy of H). A robust loss acts per residual block, so it gets one row per block; the
/// squared loss gets chunks of rows, which is the same least-squares problem with a fraction of
/// Ceres' per-block memory and time.
class RowsCost final : public ceres::CostFunction {
 public:
  RowsCost(const double* h_rows, const double* y, int rows, const double* f, double w)
      : h_(h_rows), y_(y), f_(f), w_(w) {
    set_num_residuals(rows);
    mutable_parameter_block_sizes()->push_back(kNumParams);
  }
  bool Evaluate(double const* const* x, double* residual, double** jacobian) const override {
    const int rows = num_residuals();
    for (int i = 0; i < rows; ++i) residual[i] = row_residual(h_ + static_cast<std::ptrdiff_t>(i) * kNumParams, y_[i], x[0]);
    if (jacobian != nullptr && jacobian[0] != nullptr) {
      for (int i = 0; i < rows; ++i) {  // row-major, as Ceres wants
        const double* h = h_ + static_cast<std::ptrdiff_t>(i) * kNumParams;
        for (int j = 0; j < kNumParams; ++j) jacobian[0][i * kNumParams + j] = h[j] * f_[j];
      }
    }
    return true;
  }
  /// The residual exactly as Evaluate computes it (the robust covariance reweights by it).
  double row_residual(const double* h, double y, const double* z) const {
    double s = -(y * w_);
    for (int j = 0; j < kNumParams; ++j) s += (h[j] * f_[j]) * z[j];
    return s;
  }

 private:
  const double* h_;
  const double* y_;
  const double* f_;
  double w_;
};

constexpr int kRowsPerBlock = 64;  // squared loss: rows per residual block

struct PassResult {
  Params x = Params::Zero();
  int iterations = 0;
  Matrix6 cov = Matrix6::Zero();  // of the whitened problem, display units
  std::string cov_algorithm;
};

constexpr const char* kCovarianceAlgorithm = "QR of the whitened Jacobian, (J'WJ)^-1 = (R'R)^-1";

std::unique_ptr<ceres::LossFunction> make_loss(const LossSpec& spec, double sigma) {
  const double a = spec.scale_mrad / sigma;  // the scale in whitened units
  switch (spec.kind) {
    case LossKind::kHuber: return std::make_unique<ceres::HuberLoss>(a);
    case LossKind::kCauchy: return std::make_unique<ceres::CauchyLoss>(a);
    case LossKind::kSquared: break;
  }
  return nullptr;
}

/// The robust loss's covariance, as ceres::Covariance computes it with apply_loss_function:
/// each row of the Jacobian times sqrt(rho'(r_i^2)) at the solution (Ceres' Corrector; the
/// curvature term is dropped where rho'' <= 0, which holds everywhere for Huber and Cauchy).
Matrix6 robust_covariance(const Stacked& st, const Scaling& sc, const std::vector<int>& free,
                          const std::vector<std::unique_ptr<RowsCost>>& rows, const std::array<ceres::LossFunction*, 2>& loss,
                          const double* z) {
  Eigen::VectorXd factor(st.N());
  for (int i = 0; i < st.N(); ++i) {
    const double r = rows[static_cast<std::size_t>(i)]->row_residual(st.H.row(i).data(), st.y(i), z);
    double rho[3];
    loss[i < st.np ? 0 : 1]->Evaluate(r * r, rho);
    factor(i) = std::sqrt(rho[1]);
  }
  return covariance_from(decompose(scaled_columns(st, sc, free, &factor), nullptr), sc, free);
}

/// One Ceres solve with the design's weights, from x0; optionally the covariance (from the
/// design's QR for the squared loss: the Jacobian Ceres solves with is S itself).
PassResult solve(const Stacked& st, const Design& design, const std::vector<int>& free, const LossSpec& loss,
                 const Params& x0, const std::array<bool, kNumParams>& fixed, int max_iterations,
                 bool want_covariance) {
  PassResult out;
  const Scaling& sc = design.sc;
  std::array<double, kNumParams> x{};  // z = C x, what the solver sees
  for (int j = 0; j < kNumParams; ++j) x[static_cast<std::size_t>(j)] = x0(j) * sc.c(j);

  const auto loss_p = make_loss(loss, sc.sp);
  const auto loss_y = make_loss(loss, sc.sy);
  const bool per_sample = loss.kind != LossKind::kSquared;
  std::vector<std::unique_ptr<RowsCost>> costs;  // outlive the problem, which does not own them
  ceres::Problem::Options popt;
  popt.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  popt.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  popt.enable_fast_removal = false;
  ceres::Problem problem(popt);
  costs.reserve(static_cast<std::size_t>(per_sample ? st.N() : st.N() / kRowsPerBlock + 2));
  for (int i = 0; i < st.N();) {
    // A block never spans the two channels (their weights and loss scales differ).
    const int channel_end = i < st.np ? st.np : st.N();
    const int rows = per_sample ? 1 : std::min(kRowsPerBlock, channel_end - i);
    costs.push_back(std::make_unique<RowsCost>(st.H.row(i).data(), st.y.data() + i, rows, sc.f(i, st.np), sc.w(i, st.np)));
    problem.AddResidualBlock(costs.back().get(), i < st.np ? loss_p.get() : loss_y.get(), x.data());
    i += rows;
  }
  std::vector<int> constant;
  for (int j = 0; j < kNumParams; ++j) {
    if (fixed[static_cast<std::size_t>(j)]) constant.push_back(j);
  }
  const bool all_fixed = static_cast<int>(constant.size()) == kNumParams;
  if (all_fixed) {
    problem.SetParameterBlockConstant(x.data());
  } else if (!constant.empty()) {
    problem.SetManifold(x.data(), new ceres::SubsetManifold(kNumParams, constant));
  }

  if (!all_fixed) {
    ceres::Solver::Options sopt;
    sopt.linear_solver_type = ceres::DENSE_QR;
    sopt.max_num_iterations = max_iterations;
    sopt.num_threads = 1;
    sopt.logging_type = ceres::SILENT;
    sopt.minimizer_progress_to_stdout = false;
    sopt.function_tolerance = 1e-12;
    sopt.gradient_tolerance = 1e-12;
    sopt.parameter_tolerance = 1e-12;
    ceres::Solver::Summary summary;
    ceres::Solve(sopt, &problem, &summary);
    out.iterations = static_cast<int>(summary.iterations.size());
    if (summary.termination_type != ceres::CONVERGENCE || !summary.IsSolutionUsable()) {
      throw FitError(fmt::format("the solver did not converge ({}: {})",
                                 ceres::TerminationTypeToString(summary.termination_type), summary.message));
    }
  }
  for (int j = 0; j < kNumParams; ++j) out.x(j) = x[static_cast<std::size_t>(j)] / sc.c(j);

  if (want_covariance && !all_fixed) {
    // (J'WJ)^-1 of the Jacobian Ceres solved with, from a QR (ceres::Covariance DENSE_SVD gives
    // the same matrix, checked in test_fit, at several times the cost).
    out.cov = per_sample ? robust_covariance(st, sc, free, costs, {loss_p.get(), loss_y.get()}, x.data())
                         : covariance_from(design.qr, sc, free);
    out.cov_algorithm = kCovarianceAlgorithm;
  }
  return out;
}

/// Identifiability of the free parameters from the singular values sv of the whitened,
/// column-scaled free Jacobian (col_norm: its columns' norms before scaling); throws FitError
/// naming the null-space parameters when rank-deficient. Singular values below
/// 1/sqrt(max_condition) of the largest count as zero (the condition number of J'J is their
/// squared ratio). right_vectors gives V, asked for only to name the null space.
void check_identifiable(const Params& col_norm, const Eigen::VectorXd& sv,
                        const std::function<Eigen::MatrixXd()>& right_vectors, const std::vector<int>& free, int N,
                        double max_condition) {
  const double rank_tolerance = 1.0 / std::sqrt(max_condition);
  const auto nf = static_cast<int>(free.size());
  if (nf == 0) return;
  const auto& names = param_names();
  std::vector<std::string> dead;
  for (int j : free) {
    if (!(col_norm(j) > 0.0)) dead.push_back(names[static_cast<std::size_t>(j)]);
  }
  if (!dead.empty()) {
    throw FitError(fmt::format("not identifiable: the data carry no information on {} (fix them to known values)",
                               fmt::join(dead, ", ")));
  }
  const double smax = sv(0);
  int rank = 0;
  for (Eigen::Index k = 0; k < sv.size(); ++k) {
    if (sv(k) > rank_tolerance * smax) ++rank;
  }
  if (rank < nf) {
    // Parameters with a sizeable share of the null space (V columns rank..nf-1).
    const Eigen::MatrixXd null = right_vectors().rightCols(nf - rank);
    std::vector<std::string> involved;
    for (int k = 0; k < nf; ++k) {
      if (null.row(k).norm() > 0.1) involved.push_back(names[static_cast<std::size_t>(free[static_cast<std::size_t>(k)])]);
    }
    const std::string why = N < nf ? fmt::format("{} samples for {} free parameters", N, nf)
                                   : fmt::format("condition number of the scaled J'J above {:.0e}", max_condition);
    throw FitError(fmt::format("not identifiable ({}): the data cannot separate {} (fix some to known values "
                               "or add samples)",
                               why, fmt::join(involved, ", ")));
  }
}

/// The rank test on fewer samples than free parameters (no QR: S is wider than tall).
void check_identifiable_short(const Stacked& st, const std::vector<int>& free, double max_condition) {
  const Scaling sc = make_scaling(st, 1.0, 1.0);
  const Eigen::MatrixXd S = scaled_columns(st, sc, free);
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(S, Eigen::ComputeFullV);
  check_identifiable(sc.norm, svd.singularValues(), [&] { return Eigen::MatrixXd(svd.matrixV()); }, free, st.N(),
                     max_condition);
}

/// The last part of the identifiability rule: a headline 1-sigma beyond any physical value
/// of its parameter means the record does not determine it; name each such parameter.
void check_sigma_limits(const FitResult& res, const std::vector<int>& free, const IdentifiabilityLimits& lim) {
  std::vector<std::string> undetermined;
  for (int j : free) {
    const bool rate = j == kThetaRateN0 || j == kPsiRateN0;
    const double limit = rate ? lim.max_rate_sigma_mrad_s : lim.max_angle_sigma_mrad;
    if (!(res.sigma(j) <= limit)) {
      undetermined.push_back(fmt::format("{} (1-sigma {:.3g} {} > {:.3g})", param_names()[static_cast<std::size_t>(j)],
                                         res.sigma(j), param_units()[static_cast<std::size_t>(j)], limit));
    }
  }
  if (undetermined.empty()) return;
  throw FitError(fmt::format("not identifiable: {} samples do not determine {} (fix them to known values)",
                             res.n_samples, fmt::join(undetermined, ", ")));
}

/// Fixed and free parameters; the start point is the fixed values and zero elsewhere.
std::vector<int> free_parameters(const FitOptions& options, FitResult& res, Params& x0) {
  std::vector<int> free;
  x0 = Params::Zero();
  for (int j = 0; j < kNumParams; ++j) {
    const auto& f = options.fixed[static_cast<std::size_t>(j)];
    res.fixed[static_cast<std::size_t>(j)] = f.has_value();
    if (f) {
      if (!std::isfinite(*f)) throw FitError(fmt::format("the fixed value of {} is not finite", param_names()[static_cast<std::size_t>(j)]));
      x0(j) = *f;
    } else {
      free.push_back(j);
    }
  }
  for (const auto& given : {options.pitch_noise_mrad, options.yaw_noise_mrad}) {
    if (given && !(*given > 0.0 && std::isfinite(*given))) throw FitError("a channel noise must be > 0 mrad");
  }
  return free;
}

/// What the fit passes between its stages: the stacked problem, the parameters and weights.
struct FitState {
  Stacked st;
  Params x0 = Params::Zero();
  std::vector<int> free;
  bool estimate_pitch = false, estimate_yaw = false, robust = false;
  double sp = 1.0, sy = 1.0;  // channel sigmas, mrad
  Design design;              // of the last pass: its leverages, condition number, covariance
  bool any_estimated() const { return estimate_pitch || estimate_yaw; }
};

/// Per-channel noise from first-pass residuals e: sum of squares / dof, or for a robust loss
/// the MAD, whose leverage correction sqrt(n / dof) keeps it consistent for small records.
double channel_scale(const Eigen::VectorXd& e, int first, int n, double dof, bool robust) {
  if (robust) {
    return stats::mad_sigma(std::span<const double>(e.data() + first, static_cast<std::size_t>(n))) *
           std::sqrt(n / std::max(dof, 1e-9));
  }
  return std::sqrt(e.segment(first, n).squaredNorm() / dof);
}

/// The noise of the channels to be estimated, from the residuals of the first pass (§1).
void estimate_noise(FitState& s, const PassResult& pass, const Design& first, const FitOptions& options,
                    FitResult& res) {
  const Stacked& st = s.st;
  const int N = st.N();
  const Eigen::VectorXd e = st.y - st.H * pass.x;  // data - model
  const Eigen::VectorXd& h = first.leverage;
  const double dof_p = st.np - h.head(st.np).sum();
  const double dof_y = st.ny - h.tail(st.ny).sum();
  const bool ok_p = s.estimate_pitch && dof_p >= options.min_channel_dof;
  const bool ok_y = s.estimate_yaw && dof_y >= options.min_channel_dof;
  if (ok_p) {
    s.sp = channel_scale(e, 0, st.np, dof_p, s.robust);
    res.pitch.noise_source = NoiseSource::kEstimated;
  }
  if (ok_y) {
    s.sy = channel_scale(e, st.np, st.ny, dof_y, s.robust);
    res.yaw.noise_source = NoiseSource::kEstimated;
  }
  const bool pool_p = s.estimate_pitch && !ok_p, pool_y = s.estimate_yaw && !ok_y;
  if (pool_p || pool_y) {
    // Pool: one sigma over the channels to be estimated (all of them when both are).
    double pooled = 0.0;
    if (s.estimate_pitch && s.estimate_yaw) {
      pooled = channel_scale(e, 0, N, res.dof, s.robust);
    } else if (s.estimate_pitch ? options.yaw_noise_mrad.has_value() : options.pitch_noise_mrad.has_value()) {
      pooled = s.estimate_pitch ? *options.yaw_noise_mrad : *options.pitch_noise_mrad;
    } else {
      // The only channel with samples: its own estimate over all the degrees of freedom.
      pooled = s.estimate_pitch ? channel_scale(e, 0, st.np, res.dof, s.robust)
                                : channel_scale(e, st.np, st.ny, res.dof, s.robust);
    }
    if (s.estimate_pitch) {
      s.sp = pooled;
      res.pitch.noise_source = NoiseSource::kPooled;
    }
    if (s.estimate_yaw) {
      s.sy = pooled;
      res.yaw.noise_source = NoiseSource::kPooled;
    }
    res.warnings.push_back(
        fmt::format("too few samples to estimate the {} noise on its own: pooled sigma {:.4g} mrad used",
                    pool_p && pool_y ? "pitch and yaw" : (pool_p ? "pitch" : "yaw"), pooled));
  }
  if (!(s.sp > 0.0) || !(s.sy > 0.0)) {
    throw FitError("the residuals are zero: the noise cannot be estimated (give the noise of each channel)");
  }
}

/// Both passes (§1): the first with the given sigmas (unit weights elsewhere), the noise
/// estimate, and the weighted refit with the covariance.
PassResult solve_passes(FitState& s, const FitOptions& options, FitResult& res) {
  const Stacked& st = s.st;
  s.sp = options.pitch_noise_mrad.value_or(1.0);
  s.sy = options.yaw_noise_mrad.value_or(1.0);
  // One QR per pass: the rank test, the linear solution, the leverages and the covariance
  // are read off it.
  Design first = make_design(st, s.sp, s.sy, s.free, s.x0);
  check_identifiable(first.sc.norm, first.qr.sv, [&] { return first.qr.right_singular_vectors(); }, s.free, st.N(),
                     options.limits.max_condition_number);
  // For the squared loss the first fit is the linear solution itself (no Ceres needed when the
  // noise is to be estimated: it only provides residuals); robust losses need the solver.
  PassResult pass;
  if (s.robust || !s.any_estimated()) {
    const Params start = s.robust ? s.x0 : first.x_linear;
    pass = solve(st, first, s.free, options.loss, start, res.fixed, options.max_iterations, !s.any_estimated());
    res.iterations += pass.iterations;
  } else {
    pass.x = first.x_linear;
  }
  res.pitch.noise_source = st.np > 0 ? NoiseSource::kGiven : NoiseSource::kNone;
  res.yaw.noise_source = st.ny > 0 ? NoiseSource::kGiven : NoiseSource::kNone;
  if (!s.any_estimated()) {
    s.design = std::move(first);
    return pass;
  }
  estimate_noise(s, pass, first, options, res);
  // Pass 2: weights 1/sigma, starting from pass 1.
  first = Design{};  // its N x 1 leverages and the QR are not needed any more
  s.design = make_design(st, s.sp, s.sy, s.free, s.x0);
  const Params start = s.robust ? pass.x : s.design.x_linear;
  pass = solve(st, s.design, s.free, options.loss, start, res.fixed, options.max_iterations, true);
  res.iterations += pass.iterations;
  return pass;
}

/// B M B of the sandwich estimator, made exactly symmetric (the products round differently
/// on either side of the diagonal).
Eigen::MatrixXd sandwich(const Eigen::MatrixXd& bread, const Eigen::MatrixXd& middle) {
  const Eigen::MatrixXd c = bread * middle * bread;
  return 0.5 * (c + c.transpose());
}

/// No variance below zero and no eigenvalue of the correlation matrix below -1e-12 (the
/// parameters' scales differ by 1e3, so the test is on the scale-free matrix).
bool positive_semidefinite(const Eigen::MatrixXd& c) {
  const Eigen::Index p = c.rows();
  if (p == 0) return true;
  SmallVector d(p);
  for (Eigen::Index a = 0; a < p; ++a) {
    if (!(c(a, a) >= 0.0)) return false;
    d(a) = c(a, a) > 0.0 ? 1.0 / std::sqrt(c(a, a)) : 0.0;
  }
  const Small corr = d.asDiagonal() * c * d.asDiagonal();
  // Cholesky of corr + 1e-12 I succeeds exactly when the smallest eigenvalue is above -1e-12
  // (up to its rounding, ~1e-15): the common case decided at a fifth of the eigen solver's cost.
  Small shifted = corr;
  shifted.diagonal().array() += 1e-12;
  if (corr.allFinite() && Eigen::LLT<Small>(shifted).info() == Eigen::Success) return true;
  const Eigen::SelfAdjointEigenSolver<Small> eig(corr, Eigen::EigenvaluesOnly);
  return eig.eigenvalues().minCoeff() >= -1e-12;
}

/// The nearest positive semi-definite matrix in the correlation scale: negative eigenvalues of
/// the correlation matrix clipped to zero, the scales put back. The Bartlett-weighted sandwich is
/// PSD in exact arithmetic, but with a bread of condition ~1e12 (samples microseconds apart, the
/// numeric fuzzer's finding crash-6aa7b87c) rounding leaves eigenvalues near -1e-6.
Eigen::MatrixXd clipped_to_psd(const Eigen::MatrixXd& c) {
  const Eigen::Index p = c.rows();
  Eigen::VectorXd d(p);
  for (Eigen::Index a = 0; a < p; ++a) d(a) = c(a, a) > 0.0 ? std::sqrt(c(a, a)) : 0.0;
  Eigen::MatrixXd corr = c;
  for (Eigen::Index a = 0; a < p; ++a)
    for (Eigen::Index b = 0; b < p; ++b) corr(a, b) = d(a) > 0.0 && d(b) > 0.0 ? c(a, b) / (d(a) * d(b)) : 0.0;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (corr + corr.transpose()));
  const Eigen::VectorXd lambda = eig.eigenvalues().cwiseMax(0.0);
  corr = eig.eigenvectors() * lambda.asDiagonal() * eig.eigenvectors().transpose();
  return d.asDiagonal() * corr * d.asDiagonal();
}

/// Whiteness statistic and coloured-residual lags of one channel, and its share of the
/// sandwich's middle term sum_i sum_j J_i' R(|i-j|) J_j (§2), as J' (T J) with T the banded
/// Toeplitz matrix of the kept lags: O(n K) or O(n log n), never n x n.
/// With `bartlett`, the kept lags are weighted 1 - k/(K+1) (see coloured_covariance).
void channel_colour(ChannelFit& ch, const Eigen::VectorXd& u, const Stacked& st, const std::vector<int>& free,
                    double w, int first, int n, Eigen::MatrixXd& middle, bool bartlett) {
  if (n == 0) return;
  const std::span<const double> seq(u.data() + first, static_cast<std::size_t>(n));
  stats::ColouredLags lags = stats::coloured_lags(seq);
  const stats::LjungBox lb = stats::ljung_box(lags.acf, static_cast<std::size_t>(n), stats::ljung_box_lags(seq.size()));
  ch.ljung_box_lags = lb.lags;
  ch.ljung_box_q = lb.q;
  ch.coloured_lags = lags.lags;
  ch.acf_band = stats::white_band(static_cast<std::size_t>(n));
  // R(k) with the channel's degrees-of-freedom correction, so that with K = 0 the correction
  // reduces to the white covariance.
  const std::vector<double> R = stats::lag_covariances(lags, ch.dof > 0.5 ? n / ch.dof : 1.0, bartlett);
  ch.acf = std::move(lags.acf);
  // The channel's whitened free Jacobian J_c (rows H_i w), and J_c' T J_c.
  Eigen::MatrixXd block(n, static_cast<Eigen::Index>(free.size()));
  for (int i = 0; i < n; ++i) {
    for (std::size_t k = 0; k < free.size(); ++k) block(i, static_cast<Eigen::Index>(k)) = st.H(first + i, free[k]) * w;
  }
  middle += stats::toeplitz_quadratic_forms(R, block);
}

/// Residuals, chi2, per-channel statistics, white and coloured covariances (§2).
void residual_statistics(const FitState& s, const PassResult& pass, const FitOptions& options, FitResult& res) {
  const Stacked& st = s.st;
  const int nf = static_cast<int>(s.free.size());
  const double wp = 1.0 / s.sp, wy = 1.0 / s.sy;  // whitening weights
  res.condition_number = s.design.condition_number();
  const Eigen::VectorXd model_v = st.H * res.value;
  const Eigen::VectorXd e = st.y - model_v;
  Eigen::VectorXd u(st.N());  // whitened
  u.head(st.np) = e.head(st.np) * wp;
  u.tail(st.ny) = e.tail(st.ny) * wy;
  res.chi2 = u.squaredNorm();
  const Eigen::VectorXd& lev = s.design.leverage;
  auto fill_channel = [&](ChannelFit& ch, int first, int n) {
    ch.n = n;
    ch.residual_mrad.assign(e.data() + first, e.data() + first + n);
    ch.model_mrad.assign(model_v.data() + first, model_v.data() + first + n);
    ch.rms_mrad = n > 0 ? std::sqrt(e.segment(first, n).squaredNorm() / n) : 0.0;
    ch.dof = n - lev.segment(first, n).sum();
  };
  fill_channel(res.pitch, 0, st.np);
  fill_channel(res.yaw, st.np, st.ny);

  // White covariance: (J'WJ)^-1 of the whitened problem, rescaled by chi2/dof when
  // a noise was estimated (robust fits: the MAD scale already is the estimate).
  res.variance_factor = (s.any_estimated() && !s.robust && res.dof > 0) ? res.chi2 / res.dof : 1.0;
  const Matrix6& bread = pass.cov;  // (J'WJ)^-1, display units, zero rows for fixed params
  res.cov_white = bread * res.variance_factor;

  // Whiteness (Ljung-Box, both channels summed) and the coloured-residual correction.
  bool bartlett_weighted = false;
  const auto coloured_middle = [&](bool bartlett) {
    Eigen::MatrixXd middle = Eigen::MatrixXd::Zero(nf, nf);
    channel_colour(res.pitch, u, st, s.free, wp, 0, st.np, middle, bartlett);
    channel_colour(res.yaw, u, st, s.free, wy, st.np, st.ny, middle, bartlett);
    return middle;
  };
  const Eigen::MatrixXd middle = coloured_middle(false);
  res.ljung_box_q = res.pitch.ljung_box_q + res.yaw.ljung_box_q;
  res.ljung_box_dof = res.pitch.ljung_box_lags + res.yaw.ljung_box_lags;
  res.ljung_box_p = stats::chi2_sf(res.ljung_box_q, res.ljung_box_dof);
  if (nf > 0) {
    Eigen::MatrixXd bread_free(nf, nf);
    for (int a = 0; a < nf; ++a) {
      for (int b = 0; b < nf; ++b) bread_free(a, b) = bread(s.free[static_cast<std::size_t>(a)], s.free[static_cast<std::size_t>(b)]);
    }
    Eigen::MatrixXd cf = sandwich(bread_free, middle);
    if (!positive_semidefinite(cf)) {
      // The rectangular truncation of the autocovariance (Morelli-Klein) is not positive
      // semi-definite in general (the numeric fuzzer found such records); Bartlett weights
      // make it so: the biased sample autocovariance and the triangle window are both PSD
      // Toeplitz sequences, and so is their Schur product (Newey-West). docs/fitting.md §2.
      cf = sandwich(bread_free, coloured_middle(true));
      bartlett_weighted = true;
      if (!positive_semidefinite(cf)) cf = clipped_to_psd(cf);  // rounding only (see clipped_to_psd)
    }
    for (int a = 0; a < nf; ++a) {
      for (int b = 0; b < nf; ++b) res.cov_coloured(s.free[static_cast<std::size_t>(a)], s.free[static_cast<std::size_t>(b)]) = cf(a, b);
    }
  }
  res.whiteness_level = options.whiteness_level;
  res.coloured_headline = res.ljung_box_dof > 0 && res.ljung_box_p < options.whiteness_level;
  if (bartlett_weighted && res.coloured_headline) {
    res.warnings.push_back(
        "the coloured-residual covariance with the kept lags as estimated was not positive semi-definite: "
        "its lags are Bartlett-weighted (1 - k/(K+1))");
  }
}

/// The headline covariance (white, or coloured floored at white when the whiteness test
/// rejects), sigmas and correlations.
void headline_covariance(const std::vector<int>& free, FitResult& res) {
  if (res.coloured_headline) {
    // Coloured covariance, each sigma floored at the white one (never optimistic); the
    // scaling D C D keeps the coloured correlations.
    Params d = Params::Ones();
    for (int j : free) {
      const double cw = res.cov_white(j, j), cc = res.cov_coloured(j, j);
      d(j) = cc > 0.0 ? std::max(1.0, std::sqrt(cw / cc)) : 0.0;
    }
    res.covariance = d.asDiagonal() * res.cov_coloured * d.asDiagonal();
    for (int j : free) {
      if (d(j) == 0.0) {
        // Coloured variance zero: the white variance for j, uncorrelated with the others
        // (copying white cross terms into a coloured matrix could break positive
        // semi-definiteness).
        res.covariance.row(j).setZero();
        res.covariance.col(j).setZero();
        res.covariance(j, j) = res.cov_white(j, j);
      }
    }
  } else {
    res.covariance = res.cov_white;
  }
  for (int j = 0; j < kNumParams; ++j) {
    res.sigma_white(j) = std::sqrt(std::max(0.0, res.cov_white(j, j)));
    res.sigma_coloured(j) = std::sqrt(std::max(0.0, res.cov_coloured(j, j)));
    res.sigma(j) = std::sqrt(std::max(0.0, res.covariance(j, j)));
  }
}

void add_warnings(const FitState& s, const FitOptions& options, FitResult& res) {
  if (s.st.np == 0) res.warnings.push_back("no pitch samples: the fit uses yaw only");
  if (s.st.ny == 0) res.warnings.push_back("no yaw samples: the fit uses pitch only");
  if (res.condition_number > options.ill_conditioning_limit) {
    std::vector<std::string> pairs;
    for (int a = 0; a < kNumParams; ++a) {
      for (int b = a + 1; b < kNumParams; ++b) {
        if (std::abs(res.correlation(a, b)) > 0.99) {
          pairs.push_back(fmt::format("{}/{} ({:+.4f})", param_names()[static_cast<std::size_t>(a)],
                                      param_names()[static_cast<std::size_t>(b)], res.correlation(a, b)));
        }
      }
    }
    res.warnings.push_back(fmt::format(
        "ill-conditioned: condition number of the scaled J'J is {:.3g} (> {:.0e}){}{}", res.condition_number,
        options.ill_conditioning_limit, pairs.empty() ? "" : "; strongly correlated: ", fmt::join(pairs, ", ")));
  }
  if (res.coloured_headline) {
    res.warnings.push_back(fmt::format(
        "residuals are not white (Ljung-Box Q = {:.2f}, {} lags, p = {:.3g} < {}): the headline 1-sigma values "
        "are corrected for coloured residuals",
        res.ljung_box_q, res.ljung_box_dof, res.ljung_box_p, options.whiteness_level));
  }
}

}  // namespace

FitResult fit(const TwoBodyModel& model, const FitSamples& samples, const FitOptions& options) {
  FitResult res;
  FitState s;
  Stacked& st = s.st;
  st.np = static_cast<int>(samples.pitch.size());
  st.ny = static_cast<int>(samples.yaw.size());
  const int N = st.N();
  stack_influence_rows(model, samples, st.H);
  st.y.resize(N);
  for (int i = 0; i < st.np; ++i) st.y(i) = samples.pitch.value_mrad[static_cast<std::size_t>(i)];
  for (int i = 0; i < st.ny; ++i) st.y(st.np + i) = samples.yaw.value_mrad[static_cast<std::size_t>(i)];
  s.free = free_parameters(options, res, s.x0);
  const int nf = static_cast<int>(s.free.size());
  res.n_samples = N;
  res.n_free = nf;
  res.dof = N - nf;
  if (N == 0) throw FitError("not identifiable: there are no samples in the fit window");
  if (N < nf) {
    // Rank can be at most N: name the null space from the (unweighted) Jacobian.
    check_identifiable_short(st, s.free, options.limits.max_condition_number);
    throw FitError(fmt::format("not identifiable: {} samples for {} free parameters", N, nf));
  }
  check_sampling(model, samples, options);
  s.estimate_pitch = st.np > 0 && !options.pitch_noise_mrad;
  s.estimate_yaw = st.ny > 0 && !options.yaw_noise_mrad;
  s.robust = options.loss.kind != LossKind::kSquared;

  const PassResult pass = solve_passes(s, options, res);
  res.value = pass.x;
  for (int j = 0; j < kNumParams; ++j) {
    if (res.fixed[static_cast<std::size_t>(j)]) res.value(j) = s.x0(j);  // exactly the given value
  }
  res.covariance_algorithm = pass.cov_algorithm;
  res.pitch.noise_mrad = st.np > 0 ? s.sp : 0.0;
  res.yaw.noise_mrad = st.ny > 0 ? s.sy : 0.0;

  residual_statistics(s, pass, options, res);
  headline_covariance(s.free, res);
  check_sigma_limits(res, s.free, options.limits);
  res.correlation = stats::correlation(res.covariance);
  res.interval_factor = s.any_estimated() ? stats::t95(res.dof) : stats::t95(0);
  add_warnings(s, options, res);
  return res;
}

}  // namespace lever
