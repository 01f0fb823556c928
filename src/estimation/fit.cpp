// Least-squares fit of the two-body influence functions (docs/fitting.md).
//
// Rows of the problem: one residual block per sample (pitch samples first, then yaw), each a
// ceres::SizedCostFunction<1, 6> with residual (model - data) / sigma_channel and the
// analytic Jacobian h_i / sigma_channel, h_i the precomputed influence row. Parameters in
// display units (mrad, mrad/s), which are well scaled for the solver.
#include "lever/estimation/fit.hpp"

#include <algorithm>
#include <cmath>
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
constexpr double kMilli = 1000.0;  // rad -> mrad, rad/s -> mrad/s (same factor for all six)
}  // namespace

const std::array<std::string, kNumParams>& param_units() {
  static const std::array<std::string, kNumParams> units = {"mrad",   "mrad", "mrad/s",
                                                            "mrad/s", "mrad", "mrad"};
  return units;
}

int param_index(std::string_view name) {
  const auto& names = param_names();
  for (int j = 0; j < kNumParams; ++j) {
    if (names[static_cast<std::size_t>(j)] == name) return j;
  }
  return -1;
}

Params to_display(const Params& si) { return si * kMilli; }
Params to_si(const Params& display) { return display / kMilli; }

std::string LossSpec::str() const {
  switch (kind) {
    case LossKind::kHuber: return fmt::format("huber:{}", scale_mrad);
    case LossKind::kCauchy: return fmt::format("cauchy:{}", scale_mrad);
    case LossKind::kSquared: break;
  }
  return "none";
}

namespace {
double parse_double(std::string_view text, const std::string& what) {
  std::string s(text);
  std::size_t used = 0;
  double v = 0.0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    throw std::invalid_argument(fmt::format("{}: '{}' is not a number", what, s));
  }
  if (used != s.size()) throw std::invalid_argument(fmt::format("{}: '{}' is not a number", what, s));
  if (!std::isfinite(v)) throw std::invalid_argument(fmt::format("{}: '{}' is not finite", what, s));
  return v;
}
}  // namespace

LossSpec parse_loss(std::string_view text) {
  if (text == "none" || text == "squared" || text == "l2") return {};
  const auto colon = text.find(':');
  const std::string_view kind = text.substr(0, colon);
  LossSpec spec;
  if (kind == "huber") {
    spec.kind = LossKind::kHuber;
  } else if (kind == "cauchy") {
    spec.kind = LossKind::kCauchy;
  } else {
    throw std::invalid_argument(
        fmt::format("unknown loss '{}' (use huber:S, cauchy:S with S in mrad, or none)", text));
  }
  if (colon == std::string_view::npos) {
    throw std::invalid_argument(fmt::format("loss '{}' needs a scale in mrad, e.g. {}:0.3", text, kind));
  }
  spec.scale_mrad = parse_double(text.substr(colon + 1), "loss scale");
  if (!(spec.scale_mrad > 0.0)) {
    throw std::invalid_argument(fmt::format("loss scale must be > 0 mrad (got '{}')", text.substr(colon + 1)));
  }
  return spec;
}

std::pair<int, double> parse_fix(std::string_view text) {
  const auto eq = text.find('=');
  if (eq == std::string_view::npos) {
    throw std::invalid_argument(fmt::format("'{}' is not NAME=VALUE (names: {})", text,
                                            fmt::join(param_names(), ", ")));
  }
  const std::string_view name = text.substr(0, eq);
  const int j = param_index(name);
  if (j < 0) {
    throw std::invalid_argument(fmt::format("unknown parameter '{}' (names: {})", name,
                                            fmt::join(param_names(), ", ")));
  }
  const double value = parse_double(text.substr(eq + 1), std::string(name));
  return {j, value};
}

std::string_view to_string(NoiseSource source) {
  switch (source) {
    case NoiseSource::kGiven: return "given";
    case NoiseSource::kEstimated: return "estimated";
    case NoiseSource::kPooled: return "pooled";
    case NoiseSource::kNone: break;
  }
  return "none";
}

namespace {
void add_channel(const Channel& in, double t_eog_ms, std::optional<double> t_max_ms, ChannelSamples& out) {
  for (std::size_t i = 0; i < in.time_ms.size(); ++i) {
    const double rel_ms = in.time_ms[i] - t_eog_ms;
    if (t_max_ms && rel_ms > *t_max_ms) continue;
    out.t_s.push_back(rel_ms / 1000.0);
    out.time_ms.push_back(in.time_ms[i]);
    out.value_mrad.push_back(in.value_mrad[i]);
    out.line.push_back(i < in.line.size() ? in.line[i] : 0);
  }
}

void add_synthetic(const std::vector<double>& t_ms, const std::vector<double>& v, ChannelSamples& out) {
  if (t_ms.size() != v.size()) throw std::invalid_argument("make_samples: times and values differ in length");
  for (std::size_t i = 0; i < t_ms.size(); ++i) {
    out.t_s.push_back(t_ms[i] / 1000.0);
    out.time_ms.push_back(t_ms[i]);
    out.value_mrad.push_back(v[i]);
    out.line.push_back(0);
  }
}
}  // namespace

FitSamples select_samples(const LeverRecord& record, std::optional<double> t_max_ms) {
  FitSamples s;
  s.t_eog_ms = record.t_eog_ms;
  add_channel(record.pitch, record.t_eog_ms, t_max_ms, s.pitch);
  add_channel(record.yaw, record.t_eog_ms, t_max_ms, s.yaw);
  return s;
}

FitSamples make_samples(const std::vector<double>& pitch_time_ms, const std::vector<double>& pitch_mrad,
                        const std::vector<double>& yaw_time_ms, const std::vector<double>& yaw_mrad) {
  FitSamples s;
  add_synthetic(pitch_time_ms, pitch_mrad, s.pitch);
  add_synthetic(yaw_time_ms, yaw_mrad, s.yaw);
  return s;
}

Eigen::MatrixXd stacked_influence(const TwoBodyModel& model, const FitSamples& samples) {
  const std::size_t np = samples.pitch.size(), ny = samples.yaw.size();
  // Union of the instants (both channels are sorted): merge, remembering each sample's row.
  std::vector<double> t;
  t.reserve(np + ny);
  std::vector<Eigen::Index> row_p(np), row_y(ny);
  std::size_t i = 0, k = 0;
  while (i < np || k < ny) {
    const double tp = i < np ? samples.pitch.t_s[i] : std::numeric_limits<double>::infinity();
    const double ty = k < ny ? samples.yaw.t_s[k] : std::numeric_limits<double>::infinity();
    const double tn = std::min(tp, ty);
    if (t.empty() || t.back() != tn) t.push_back(tn);
    const auto r = static_cast<Eigen::Index>(t.size() - 1);
    if (tp == tn) row_p[i++] = r;
    if (ty == tn) row_y[k++] = r;
  }
  const auto n = static_cast<Eigen::Index>(t.size());
  Eigen::MatrixXd hp(n, kNumParams), hy(n, kNumParams);
  if (n > 0) model.influence(t, hp, hy);
  Eigen::MatrixXd H(static_cast<Eigen::Index>(np + ny), kNumParams);
  for (std::size_t a = 0; a < np; ++a) H.row(static_cast<Eigen::Index>(a)) = hp.row(row_p[a]);
  for (std::size_t a = 0; a < ny; ++a) H.row(static_cast<Eigen::Index>(np + a)) = hy.row(row_y[a]);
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
/// "7 pitch samples", "22 pitch and 25 yaw samples".
std::string describe_samples(const FitSamples& s) {
  if (s.yaw.size() == 0) return fmt::format("{} pitch samples", s.pitch.size());
  if (s.pitch.size() == 0) return fmt::format("{} yaw samples", s.yaw.size());
  return fmt::format("{} pitch and {} yaw samples", s.pitch.size(), s.yaw.size());
}

/// Time from the first to the last sample of either channel, ms.
double record_span_ms(const FitSamples& s) {
  double first = std::numeric_limits<double>::infinity(), last = -first;
  for (const ChannelSamples* c : {&s.pitch, &s.yaw}) {
    if (c->size() == 0) continue;
    first = std::min(first, c->time_ms.front());
    last = std::max(last, c->time_ms.back());
  }
  return last > first ? last - first : 0.0;
}

/// Longest period of the bending modes seen from the ground, ms (0 when there is none).
double bending_period_ms(const TwoBodyModel& model) {
  double period_ms = 0.0;
  for (const Mode& m : model.modes()) {
    if (m.kind == "bending" && m.inertial_frequency_hz > 0.0) period_ms = std::max(period_ms, 1000.0 / m.inertial_frequency_hz);
  }
  return period_ms;
}
}  // namespace

void check_sampling(const TwoBodyModel& model, const FitSamples& samples, const FitOptions& options) {
  const int N = static_cast<int>(samples.size());
  int nf = 0;
  for (const auto& f : options.fixed) nf += f ? 0 : 1;
  if (N == 0) throw FitError("not identifiable: there are no samples in the fit window");
  if (N < nf) throw FitError(fmt::format("not identifiable: {} samples for {} free parameters", N, nf));
  const IdentifiabilityLimits& lim = options.limits;
  const double span_ms = record_span_ms(samples);
  const std::string what = fmt::format("{} over {:.3g} ms cannot determine {} parameters", describe_samples(samples),
                                       span_ms, nf);
  if (lim.require_bending_period && nf == kNumParams) {
    const double bending_ms = bending_period_ms(model);
    if (span_ms < bending_ms) {
      throw FitError(fmt::format("{}: the record is shorter than one bending period ({:.3g} ms)", what, bending_ms));
    }
    const double spin_ms = 2000.0 * std::numbers::pi / std::abs(model.rocket().spin_rate_rad_s);
    if ((samples.pitch.size() == 0 || samples.yaw.size() == 0) && span_ms < spin_ms) {
      throw FitError(fmt::format("{}: a single channel must span one spin period ({:.3g} ms) to separate the modes "
                                 "(the spin turns the bending plane through the missing channel)",
                                 what, spin_ms));
    }
  }
  const bool estimated = (samples.pitch.size() > 0 && !options.pitch_noise_mrad) ||
                         (samples.yaw.size() > 0 && !options.yaw_noise_mrad);
  if (estimated && N - nf < lim.min_residual_dof) {
    throw FitError(fmt::format("{} samples for {} free parameters leave {} residual degrees of freedom, fewer than "
                               "the {} a noise estimate needs (give the noise of each channel)",
                               N, nf, N - nf, lim.min_residual_dof));
  }
}

namespace {

/// Consecutive whitened, column-scaled rows r_i = hw_i . z - yw_i with Jacobian hw_i, read in
/// place from the solve's matrix (no copy per sample). A robust loss acts per residual block,
/// so it gets one row per block; the squared loss gets chunks of rows, which is the same
/// least-squares problem with a fraction of Ceres' per-block memory and time.
class RowsCost final : public ceres::CostFunction {
 public:
  RowsCost(const double* hw_rows, const double* yw, int rows) : hw_(hw_rows), yw_(yw) {
    set_num_residuals(rows);
    mutable_parameter_block_sizes()->push_back(kNumParams);
  }
  bool Evaluate(double const* const* x, double* residual, double** jacobian) const override {
    const int rows = num_residuals();
    for (int i = 0; i < rows; ++i) {
      const double* h = hw_ + static_cast<std::ptrdiff_t>(i) * kNumParams;
      double s = -yw_[i];
      for (int j = 0; j < kNumParams; ++j) s += h[j] * x[0][j];
      residual[i] = s;
    }
    if (jacobian != nullptr && jacobian[0] != nullptr) {
      std::copy(hw_, hw_ + static_cast<std::ptrdiff_t>(rows) * kNumParams, jacobian[0]);  // row-major, as Ceres wants
    }
    return true;
  }

 private:
  const double* hw_;
  const double* yw_;
};

constexpr int kRowsPerBlock = 64;  // squared loss: rows per residual block

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, kNumParams, Eigen::RowMajor>;

/// The stacked problem: rows 0..np-1 pitch, np..N-1 yaw.
struct Stacked {
  RowMatrix H;          // influence rows (display units in, mrad out)
  Eigen::VectorXd y;    // data, mrad
  int np = 0, ny = 0;
  int N() const { return np + ny; }
};

struct PassResult {
  Params x = Params::Zero();
  int iterations = 0;
  Matrix6 cov = Matrix6::Zero();  // of the whitened problem, display units
  std::string cov_algorithm;
};

std::unique_ptr<ceres::LossFunction> make_loss(const LossSpec& spec, double sigma) {
  const double a = spec.scale_mrad / sigma;  // the scale in whitened units
  switch (spec.kind) {
    case LossKind::kHuber: return std::make_unique<ceres::HuberLoss>(a);
    case LossKind::kCauchy: return std::make_unique<ceres::CauchyLoss>(a);
    case LossKind::kSquared: break;
  }
  return nullptr;
}

/// One Ceres solve with weights 1/sigma per channel; optionally the covariance.
PassResult solve(const Stacked& st, double sigma_pitch, double sigma_yaw, const LossSpec& loss,
                 const Params& x0, const std::array<bool, kNumParams>& fixed, int max_iterations,
                 bool want_covariance) {
  PassResult out;
  // The solver sees column-scaled parameters z_j = c_j x_j, c_j the norm of the whitened
  // influence column: mrad and mrad/s are already well scaled for the GEM 8 records, but a
  // short window or a single channel can leave columns differing by orders of magnitude, and
  // the covariance's rank test should judge the shape of the columns, not their size.
  std::array<double, kNumParams> c{};
  for (int j = 0; j < kNumParams; ++j) {
    double s2 = 0.0;
    for (int i = 0; i < st.N(); ++i) {
      const double w = st.H(i, j) / (i < st.np ? sigma_pitch : sigma_yaw);
      s2 += w * w;
    }
    c[static_cast<std::size_t>(j)] = s2 > 0.0 ? std::sqrt(s2) : 1.0;
  }
  std::array<double, kNumParams> x{};
  for (int j = 0; j < kNumParams; ++j) x[static_cast<std::size_t>(j)] = x0(j) * c[static_cast<std::size_t>(j)];

  ceres::Problem::Options popt;
  popt.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  popt.enable_fast_removal = false;
  ceres::Problem problem(popt);
  const auto loss_p = make_loss(loss, sigma_pitch);
  const auto loss_y = make_loss(loss, sigma_yaw);
  // The whitened, scaled rows live here for the whole solve and covariance.
  RowMatrix hw(st.N(), kNumParams);
  Eigen::VectorXd yw(st.N());
  for (int i = 0; i < st.N(); ++i) {
    const double s = i < st.np ? sigma_pitch : sigma_yaw;
    for (int j = 0; j < kNumParams; ++j) hw(i, j) = st.H(i, j) / (s * c[static_cast<std::size_t>(j)]);
    yw(i) = st.y(i) / s;
  }
  const bool per_sample = loss.kind != LossKind::kSquared;
  for (int i = 0; i < st.N();) {
    // A block never spans the two channels (their losses differ in scale).
    const int channel_end = i < st.np ? st.np : st.N();
    const int rows = per_sample ? 1 : std::min(kRowsPerBlock, channel_end - i);
    problem.AddResidualBlock(new RowsCost(hw.row(i).data(), yw.data() + i, rows),
                             i < st.np ? loss_p.get() : loss_y.get(), x.data());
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
  for (int j = 0; j < kNumParams; ++j) out.x(j) = x[static_cast<std::size_t>(j)] / c[static_cast<std::size_t>(j)];

  if (want_covariance && !all_fixed) {
    ceres::Covariance::Options copt;
    copt.algorithm_type = ceres::DENSE_SVD;
    copt.num_threads = 1;
    copt.apply_loss_function = true;
    copt.min_reciprocal_condition_number = 1e-16;  // fit() has already rejected rank deficiency
    ceres::Covariance covariance(copt);
    const std::vector<std::pair<const double*, const double*>> blocks = {{x.data(), x.data()}};
    if (!covariance.Compute(blocks, &problem)) {
      throw FitError("the covariance could not be computed (the problem is rank-deficient)");
    }
    Eigen::Matrix<double, kNumParams, kNumParams, Eigen::RowMajor> cm;
    covariance.GetCovarianceBlock(x.data(), x.data(), cm.data());
    const Params inv_c = Eigen::Map<const Params>(c.data()).cwiseInverse();
    out.cov = inv_c.asDiagonal() * cm * inv_c.asDiagonal();
    for (int j : constant) {  // exactly zero, whatever the SVD round-off
      out.cov.row(j).setZero();
      out.cov.col(j).setZero();
    }
    out.cov_algorithm = "ceres::Covariance DENSE_SVD";
  }
  return out;
}

/// Row weights 1/sigma of each stacked row.
Eigen::VectorXd row_weights(const Stacked& st, double sp, double sy) {
  Eigen::VectorXd w(st.N());
  w.head(st.np).setConstant(1.0 / sp);
  w.tail(st.ny).setConstant(1.0 / sy);
  return w;
}

/// Whitened Jacobian restricted to the free columns.
Eigen::MatrixXd free_jacobian(const Stacked& st, const Eigen::VectorXd& w, const std::vector<int>& free) {
  Eigen::MatrixXd J(st.N(), static_cast<Eigen::Index>(free.size()));
  for (std::size_t k = 0; k < free.size(); ++k) {
    J.col(static_cast<Eigen::Index>(k)) = st.H.col(free[k]).cwiseProduct(w);
  }
  return J;
}

/// Identifiability of the free parameters: condition number of J'J after column scaling;
/// throws FitError naming the null-space parameters when rank-deficient.
/// Singular values of the whitened, column-scaled Jacobian below 1/sqrt(max_condition) of the
/// largest count as zero (the condition number of J'J is their squared ratio).
double check_identifiable(const Eigen::MatrixXd& J, const std::vector<int>& free, int N, double max_condition) {
  const double rank_tolerance = 1.0 / std::sqrt(max_condition);
  const auto nf = static_cast<int>(free.size());
  if (nf == 0) return 1.0;
  const auto& names = param_names();
  Eigen::VectorXd scale(nf);
  std::vector<std::string> dead;
  for (int k = 0; k < nf; ++k) {
    scale(k) = J.col(k).norm();
    if (!(scale(k) > 0.0)) dead.push_back(names[static_cast<std::size_t>(free[static_cast<std::size_t>(k)])]);
  }
  if (!dead.empty()) {
    throw FitError(fmt::format("not identifiable: the data carry no information on {} (fix them to known values)",
                               fmt::join(dead, ", ")));
  }
  const Eigen::MatrixXd S = J * scale.cwiseInverse().asDiagonal();
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(S, Eigen::ComputeFullV);
  const Eigen::VectorXd& sv = svd.singularValues();
  const double smax = sv(0);
  int rank = 0;
  for (Eigen::Index k = 0; k < sv.size(); ++k) {
    if (sv(k) > rank_tolerance * smax) ++rank;
  }
  if (rank < nf) {
    // Parameters with a sizeable share of the null space (V columns rank..nf-1).
    const Eigen::MatrixXd null = svd.matrixV().rightCols(nf - rank);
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
  const double ratio = smax / sv(sv.size() - 1);
  return ratio * ratio;
}

/// Condition number of J'J after scaling J's columns to unit length.
double scaled_condition(const Eigen::MatrixXd& J) {
  if (J.cols() == 0) return 1.0;
  const Eigen::VectorXd inv = J.colwise().norm().cwiseInverse().transpose();
  const Eigen::MatrixXd S = J * inv.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(S.transpose() * S, Eigen::EigenvaluesOnly);
  const Eigen::VectorXd& ev = eig.eigenvalues();
  return ev(0) > 0.0 ? ev(ev.size() - 1) / ev(0) : std::numeric_limits<double>::infinity();
}

/// Leverages (diagonal of the hat matrix) of the whitened free Jacobian.
Eigen::VectorXd leverages(const Eigen::MatrixXd& J) {
  if (J.cols() == 0) return Eigen::VectorXd::Zero(J.rows());
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(J);
  const Eigen::MatrixXd Q = qr.householderQ() * Eigen::MatrixXd::Identity(J.rows(), J.cols());
  return Q.rowwise().squaredNorm();
}

/// Weighted linear least squares over the free columns (fixed ones at x0): the exact
/// minimiser for the squared loss, used as the solver's start.
Params linear_solution(const Stacked& st, const Eigen::VectorXd& w, const std::vector<int>& free, const Params& x0) {
  Params x = x0;
  if (free.empty()) return x;
  const Eigen::MatrixXd J = free_jacobian(st, w, free);
  const Eigen::VectorXd rhs = (st.y - st.H * x0).cwiseProduct(w);
  const Eigen::VectorXd dx = J.colPivHouseholderQr().solve(rhs);
  for (std::size_t k = 0; k < free.size(); ++k) x(free[k]) = x0(free[k]) + dx(static_cast<Eigen::Index>(k));
  return x;
}

double median_abs(std::vector<double> v) {
  if (v.empty()) return 0.0;
  for (double& x : v) x = std::abs(x);
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  double m = *mid;
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), mid));
  return m;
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
  bool any_estimated() const { return estimate_pitch || estimate_yaw; }
};

/// Per-channel noise from first-pass residuals e: sum of squares / dof, or for a robust loss
/// the MAD, whose leverage correction sqrt(n / dof) keeps it consistent for small records.
double channel_scale(const Eigen::VectorXd& e, int first, int n, double dof, bool robust) {
  if (robust) {
    std::vector<double> v(e.data() + first, e.data() + first + n);
    return 1.482602218505602 * median_abs(v) * std::sqrt(n / std::max(dof, 1e-9));
  }
  return std::sqrt(e.segment(first, n).squaredNorm() / dof);
}

/// The noise of the channels to be estimated, from the residuals of the first pass (§1).
void estimate_noise(FitState& s, const PassResult& pass, const FitOptions& options, FitResult& res) {
  const Stacked& st = s.st;
  const int N = st.N();
  const Eigen::VectorXd e = st.y - st.H * pass.x;  // data - model
  const Eigen::VectorXd h = leverages(free_jacobian(st, row_weights(st, s.sp, s.sy), s.free));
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
      // (Reading the other channel's absent noise here was the uninitialised read of issue 14.)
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
  check_identifiable(free_jacobian(st, row_weights(st, s.sp, s.sy), s.free), s.free, st.N(),
                     options.limits.max_condition_number);
  // For the squared loss the first fit is the linear solution itself (no Ceres needed when the
  // noise is to be estimated: it only provides residuals); robust losses need the solver.
  PassResult pass;
  if (s.robust || !s.any_estimated()) {
    const Params start = s.robust ? s.x0 : linear_solution(st, row_weights(st, s.sp, s.sy), s.free, s.x0);
    pass = solve(st, s.sp, s.sy, options.loss, start, res.fixed, options.max_iterations, !s.any_estimated());
    res.iterations += pass.iterations;
  } else {
    pass.x = linear_solution(st, row_weights(st, s.sp, s.sy), s.free, s.x0);
  }
  res.pitch.noise_source = st.np > 0 ? NoiseSource::kGiven : NoiseSource::kNone;
  res.yaw.noise_source = st.ny > 0 ? NoiseSource::kGiven : NoiseSource::kNone;
  if (s.any_estimated()) {
    estimate_noise(s, pass, options, res);
    // Pass 2: weights 1/sigma, starting from pass 1.
    const Params start = s.robust ? pass.x : linear_solution(st, row_weights(st, s.sp, s.sy), s.free, s.x0);
    pass = solve(st, s.sp, s.sy, options.loss, start, res.fixed, options.max_iterations, true);
    res.iterations += pass.iterations;
  }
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
  Eigen::VectorXd d(p);
  for (Eigen::Index a = 0; a < p; ++a) {
    if (!(c(a, a) >= 0.0)) return false;
    d(a) = c(a, a) > 0.0 ? 1.0 / std::sqrt(c(a, a)) : 0.0;
  }
  const Eigen::MatrixXd corr = d.asDiagonal() * c * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(corr, Eigen::EigenvaluesOnly);
  return eig.eigenvalues().minCoeff() >= -1e-12;
}

/// Whiteness statistic and coloured-residual lags of one channel, and its share of the
/// sandwich's middle term sum_i sum_j J_i' R(|i-j|) J_j (§2), as J' (T J) with T the banded
/// Toeplitz matrix of the kept lags: O(n K) or O(n log n), never n x n.
/// With `bartlett`, the kept lags are weighted 1 - k/(K+1) (see coloured_covariance).
void channel_colour(ChannelFit& ch, const Eigen::VectorXd& u, const Eigen::MatrixXd& J, int first, int n,
                    Eigen::MatrixXd& middle, bool bartlett) {
  if (n == 0) return;
  const std::span<const double> seq(u.data() + first, static_cast<std::size_t>(n));
  const int kmax = std::min(n - 1, std::max(1, n / 4));
  double r0 = 0.0;
  ch.acf = stats::autocorrelation(seq, std::max(kmax, 0), &r0);
  const stats::LjungBox lb = stats::ljung_box(ch.acf, static_cast<std::size_t>(n), stats::ljung_box_lags(seq.size()));
  ch.ljung_box_lags = lb.lags;
  ch.ljung_box_q = lb.q;
  // Keep lags up to the last one outside the 95% band of a white sequence.
  const double band = 1.959963984540054 / std::sqrt(static_cast<double>(n));
  int K = 0;
  for (int k = 1; k <= kmax && n >= 8; ++k) {
    if (std::abs(ch.acf[static_cast<std::size_t>(k)]) > band) K = k;
  }
  ch.coloured_lags = K;
  // R(k) of the whitened residuals with the channel's degrees-of-freedom correction, so
  // that with K = 0 the correction reduces to the white covariance.
  const double dof_factor = ch.dof > 0.5 ? n / ch.dof : 1.0;
  std::vector<double> R(static_cast<std::size_t>(K + 1));
  for (int k = 0; k <= K; ++k) {
    const double weight = bartlett ? 1.0 - k / (K + 1.0) : 1.0;
    R[static_cast<std::size_t>(k)] = weight * r0 * dof_factor * ch.acf[static_cast<std::size_t>(k)];
  }
  const auto block = J.middleRows(first, n);
  Eigen::MatrixXd TJ(n, J.cols());
  for (Eigen::Index c = 0; c < J.cols(); ++c) TJ.col(c) = stats::toeplitz_times(R, block.col(c));
  middle.noalias() += block.transpose() * TJ;
}

/// Residuals, chi2, per-channel statistics, white and coloured covariances (§2).
void residual_statistics(const FitState& s, const PassResult& pass, const FitOptions& options, FitResult& res) {
  const Stacked& st = s.st;
  const int nf = static_cast<int>(s.free.size());
  const Eigen::VectorXd w = row_weights(st, s.sp, s.sy);
  const Eigen::MatrixXd J = free_jacobian(st, w, s.free);
  res.condition_number = scaled_condition(J);
  const Eigen::VectorXd model_v = st.H * res.value;
  const Eigen::VectorXd e = st.y - model_v;
  const Eigen::VectorXd u = e.cwiseProduct(w);  // whitened
  res.chi2 = u.squaredNorm();
  const Eigen::VectorXd lev = leverages(J);
  auto fill_channel = [&](ChannelFit& ch, int first, int n) {
    ch.n = n;
    ch.residual_mrad.assign(e.data() + first, e.data() + first + n);
    ch.model_mrad.assign(model_v.data() + first, model_v.data() + first + n);
    ch.rms_mrad = n > 0 ? std::sqrt(e.segment(first, n).squaredNorm() / n) : 0.0;
    ch.dof = n - lev.segment(first, n).sum();
  };
  fill_channel(res.pitch, 0, st.np);
  fill_channel(res.yaw, st.np, st.ny);

  // White covariance: Ceres' covariance of the whitened problem, rescaled by chi2/dof when
  // a noise was estimated (robust fits: the MAD scale already is the estimate).
  res.variance_factor = (s.any_estimated() && !s.robust && res.dof > 0) ? res.chi2 / res.dof : 1.0;
  const Matrix6& bread = pass.cov;  // (J'WJ)^-1, display units, zero rows for fixed params
  res.cov_white = bread * res.variance_factor;

  // Whiteness (Ljung-Box, both channels summed) and the coloured-residual correction.
  bool bartlett_weighted = false;
  const auto coloured_middle = [&](bool bartlett) {
    Eigen::MatrixXd middle = Eigen::MatrixXd::Zero(nf, nf);
    channel_colour(res.pitch, u, J, 0, st.np, middle, bartlett);
    channel_colour(res.yaw, u, J, st.np, st.ny, middle, bartlett);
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
    }
    for (int a = 0; a < nf; ++a) {
      for (int b = 0; b < nf; ++b) res.cov_coloured(s.free[static_cast<std::size_t>(a)], s.free[static_cast<std::size_t>(b)]) = cf(a, b);
    }
  }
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
  st.H = stacked_influence(model, samples);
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
    check_identifiable(free_jacobian(st, Eigen::VectorXd::Ones(N), s.free), s.free, N, options.limits.max_condition_number);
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
