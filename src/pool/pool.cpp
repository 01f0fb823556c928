// The pool of flights (pool.hpp): first fits, the relinearised Ceres solves, the shared
// factors' covariance and the homogeneity test (docs/pool.md).
#include "lever/pool/pool.hpp"

#include <algorithm>
#include <cmath>
#include <atomic>
#include <set>
#include <stdexcept>
#include <thread>

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/estimation/linearisation.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/model/rocket_factors.hpp"
#include "lever/model/two_body.hpp"
#include "pool_detail.hpp"

namespace lever {

using pool_detail::FlightData;
using pool_detail::Linearisation;

const char* large_motion_mode_name(LargeMotionMode mode) {
  return mode == LargeMotionMode::kOn ? "on" : mode == LargeMotionMode::kOff ? "off" : "auto";
}

LargeMotionMode parse_large_motion_mode(const std::string& name) {
  if (name == "auto") return LargeMotionMode::kAuto;
  if (name == "on") return LargeMotionMode::kOn;
  if (name == "off") return LargeMotionMode::kOff;
  throw std::invalid_argument(fmt::format("'{}' is not one of auto, on, off", name));
}

std::vector<Effect> per_flight_effects() {
  std::vector<Effect> out;
  for (const EffectInfo& info : effect_catalog()) {
    const bool linear = std::all_of(info.params.begin(), info.params.end(), [](const EffectParam& p) { return p.linear; });
    if (linear && !info.params.empty()) out.push_back(info.effect);
  }
  return out;
}

std::vector<Effect> parse_per_flight(const std::vector<std::string>& names) {
  std::string allowed;
  for (const Effect e : per_flight_effects()) allowed += (allowed.empty() ? "" : ", ") + effect_info(e).name;
  std::vector<Effect> out;
  for (const std::string& name : names) {
    const std::optional<Effect> e = effect_from_name(name);
    if (!e) throw std::invalid_argument(fmt::format("'{}' is not a catalog effect (per-flight effects: {})", name, allowed));
    const std::vector<Effect> ok = per_flight_effects();
    if (std::find(ok.begin(), ok.end(), *e) == ok.end()) {
      throw std::invalid_argument(fmt::format(
          "'{}' cannot be per-flight: only effects linear in their parameters can ({})", name, allowed));
    }
    if (std::find(out.begin(), out.end(), *e) != out.end())
      throw std::invalid_argument(fmt::format("'{}' is given twice", name));
    out.push_back(*e);
  }
  return out;
}

namespace {

/// The names of the per-flight effects' parameters, in the order of a flight's vector after
/// its six (the extended model's linear block).
std::vector<std::string> per_flight_param_names(const Rocket& rocket, const std::vector<Effect>& per_flight) {
  std::vector<std::string> out;
  if (per_flight.empty()) return out;
  const ExtendedModel m(rocket, per_flight);
  for (int j = kNumParams; j < m.num_linear(); ++j) out.push_back(m.params()[static_cast<std::size_t>(j)].name);
  return out;
}

void check_share(const std::vector<int>& share) {
  if (share.empty()) throw ModelError("pool: no shared factor (--share)");
  std::set<int> seen;
  for (const int i : share) {
    if (i < 0 || i >= kNumRocketFactors) throw ModelError(fmt::format("pool: factor index {} is not a rocket factor", i));
    if (!seen.insert(i).second)
      throw ModelError(fmt::format("pool: {} is shared twice", rocket_factor_names()[static_cast<std::size_t>(i)]));
  }
}

void check_per_flight(const std::vector<Effect>& per_flight) {
  const std::vector<Effect> allowed = per_flight_effects();
  std::set<Effect> seen;
  for (const Effect e : per_flight) {
    if (std::find(allowed.begin(), allowed.end(), e) == allowed.end())
      throw ModelError(fmt::format("pool: {} cannot be a per-flight effect", effect_info(e).name));
    if (!seen.insert(e).second) throw ModelError(fmt::format("pool: {} is per-flight twice", effect_info(e).name));
  }
}

/// The fit's robust scale of a channel's residuals (docs/fitting.md §1).
double mad_scale(const Eigen::VectorXd& e) {
  return stats::mad_sigma(std::span<const double>(e.data(), static_cast<std::size_t>(e.size())));
}

/// With per-flight effects the first fit's weights are not the flight's noise: an effect it
/// leaves out (a 0.5 mrad bias against 0.1 mrad noise) is in its residuals. The flight's
/// weights and starting point come instead from the linear least-squares fit of the six and
/// the effects at the file's rocket, the noise estimated per channel as the fit estimates it
/// (unit-weight pass, residual sum of squares over n less the channel's leverage, the MAD
/// under a robust loss); a channel with fewer than min_channel_dof degrees of freedom keeps
/// the first fit's sigma.
void fit_with_effects(const Rocket& rocket, const PoolOptions& o, FlightData& d, PoolFlight& out) {
  const std::vector<FlightData> one{d};
  const Eigen::MatrixXd a = pool_detail::linearise(rocket, {}, Eigen::VectorXd(), one, o.per_flight)[0].A0;
  std::array<bool, kNumParams> held{};
  for (int j = 0; j < kNumParams; ++j) held[static_cast<std::size_t>(j)] = o.fit.fixed[static_cast<std::size_t>(j)].has_value();
  const std::vector<int> free = pool_detail::free_columns(held, a.cols());
  const Eigen::Index n = d.y.size(), np = static_cast<Eigen::Index>(d.samples.pitch.size()), ny = n - np;
  Eigen::VectorXd w = Eigen::VectorXd::Ones(n);  // the given sigmas, unit weights elsewhere
  if (o.fit.pitch_noise_mrad) w.head(np).setConstant(1.0 / *o.fit.pitch_noise_mrad);
  if (o.fit.yaw_noise_mrad) w.tail(ny).setConstant(1.0 / *o.fit.yaw_noise_mrad);
  // A flight whose samples cannot tell an effect's parameters from its six (a pitch-only
  // record and a yaw bias) is left out with its reason, as a flight whose first fit fails.
  const std::vector<std::string> names = per_flight_param_names(rocket, o.per_flight);
  for (Eigen::Index c = kNumParams; c < a.cols(); ++c) {
    if (a.col(c).cwiseAbs().maxCoeff() == 0.0) {
      throw FitError(fmt::format("per-flight {}: not determined by this flight's samples",
                                 names[static_cast<std::size_t>(c - kNumParams)]));
    }
  }
  const auto solve = [&](const Eigen::VectorXd& weights, Eigen::VectorXd& leverage) {
    Eigen::MatrixXd j(n, static_cast<Eigen::Index>(free.size()));
    for (std::size_t c = 0; c < free.size(); ++c) j.col(static_cast<Eigen::Index>(c)) = weights.cwiseProduct(a.col(free[c]));
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(j);
    qr.setThreshold(1e-10);
    if (qr.rank() < j.cols())
      throw FitError(fmt::format("the per-flight effects ({}) and the six are not separable with this flight's samples",
                                 fmt::join(names, ", ")));
    Eigen::VectorXd rhs = d.y;
    for (int h = 0; h < kNumParams; ++h)
      if (held[static_cast<std::size_t>(h)]) rhs -= a.col(h) * d.p(h);
    const Eigen::LDLT<Eigen::MatrixXd> normal(j.transpose() * j);
    const Eigen::VectorXd x = normal.solve(j.transpose() * weights.cwiseProduct(rhs));
    for (std::size_t c = 0; c < free.size(); ++c) d.p(free[c]) = x(static_cast<Eigen::Index>(c));
    leverage = (j * normal.solve(j.transpose())).diagonal();
  };
  Eigen::VectorXd h;
  solve(w, h);
  const Eigen::VectorXd e = d.y - a * d.p;  // data - model
  const bool robust = o.fit.loss.kind != LossKind::kSquared;
  double sigma[2] = {out.pitch_noise_mrad, out.yaw_noise_mrad};
  const std::optional<double> given[2] = {o.fit.pitch_noise_mrad, o.fit.yaw_noise_mrad};
  for (int ch = 0; ch < 2; ++ch) {
    const Eigen::Index first = ch == 0 ? 0 : np, count = ch == 0 ? np : ny;
    const double dof = static_cast<double>(count) - h.segment(first, count).sum();
    if (given[ch] || count == 0 || dof < o.fit.min_channel_dof) continue;
    const Eigen::VectorXd ec = e.segment(first, count);
    const double s = robust ? mad_scale(ec) * std::sqrt(static_cast<double>(count) / dof) : std::sqrt(ec.squaredNorm() / dof);
    if (s > 0.0) sigma[ch] = s;
  }
  d.w.head(np).setConstant(1.0 / sigma[0]);
  d.w.tail(ny).setConstant(1.0 / sigma[1]);
  solve(d.w, h);  // the weighted start (the pooled problem moves it)
  out.pitch_noise_mrad = sigma[0];
  out.yaw_noise_mrad = sigma[1];
}

/// The flight's first fit with the file's rocket: its weights and starting point.
FlightData first_fit(const TwoBodyModel& model, const LeverRecord& record, const PoolOptions& o, PoolFlight& out) {
  FlightData d;
  d.samples = select_samples(record, o.t_max_ms);
  const FitResult f = fit(model, d.samples, o.fit);
  const auto n = static_cast<Eigen::Index>(d.samples.size());
  d.y.resize(n);
  d.w.resize(n);
  Eigen::Index row = 0;
  for (const auto* ch : {&d.samples.pitch, &d.samples.yaw}) {
    const double noise = ch == &d.samples.pitch ? f.pitch.noise_mrad : f.yaw.noise_mrad;
    for (const double v : ch->value_mrad) {
      d.y(row) = v;
      d.w(row) = 1.0 / noise;
      ++row;
    }
  }
  d.p = Eigen::VectorXd::Zero(kNumParams + static_cast<Eigen::Index>(per_flight_param_names(model.rocket(), o.per_flight).size()));
  d.p.head<kNumParams>() = f.value;
  out.samples = static_cast<int>(n);
  out.pitch_noise_mrad = f.pitch.noise_mrad;
  out.yaw_noise_mrad = f.yaw.noise_mrad;
  if (!o.per_flight.empty()) fit_with_effects(model.rocket(), o, d, out);
  out.nominal = d.p.head<kNumParams>();
  out.nominal_rate_mrad_s =
      mallaunch(model, out.nominal, Matrix6::Zero(), Eigen::Matrix2d::Zero()).magnitude_mrad_s;
  return d;
}

/// A flight's share of the reduced (Schur) system of the shared factors at its current p:
/// S_i (K x K) and the reduced gradient g_i, so that F_i = F + S_i^-1 g_i is the Gauss-Newton
/// estimate of the factors from this flight alone (docs/pool.md §3).
struct Reduced {
  Eigen::MatrixXd S;
  Eigen::VectorXd g;
  double rss = 0.0;  ///< weighted residual sum of squares
  // The flight's own parameters' covariance at given factors, (Jp'Jp)^-1, and the map of a
  // factor error into them, (Jp'Jp)^-1 Jp'Jf: with the factors' covariance C their covariance
  // in the pooled problem is (Jp'Jp)^-1 + X C X' (the p block of the joint inverse).
  std::vector<int> free;
  Eigen::MatrixXd p_cov;
  Eigen::MatrixXd X;
};

Reduced reduce(const FlightData& d, const Linearisation& lin, const std::array<bool, kNumParams>& fixed,
               const LossSpec& loss = {}) {
  const auto K = static_cast<Eigen::Index>(lin.B.size());
  const std::vector<int> free = pool_detail::free_columns(fixed, d.p.size());
  const Eigen::Index n = d.y.size();
  // Under a robust loss each row is scaled by sqrt(rho'), as Ceres' Corrector does.
  const Eigen::VectorXd w = d.w.cwiseProduct(pool_detail::robust_row_factors(d, lin, loss));
  Eigen::MatrixXd jp(n, static_cast<Eigen::Index>(free.size()));
  for (std::size_t c = 0; c < free.size(); ++c) jp.col(static_cast<Eigen::Index>(c)) = w.cwiseProduct(lin.A0.col(free[c]));
  Eigen::MatrixXd jf(n, K);
  for (Eigen::Index k = 0; k < K; ++k) jf.col(k) = w.cwiseProduct(lin.B[static_cast<std::size_t>(k)] * d.p);
  const Eigen::VectorXd r = w.cwiseProduct(d.y - lin.A0 * d.p);  // data minus model, whitened
  const Eigen::LDLT<Eigen::MatrixXd> npp(jp.transpose() * jp);
  const Eigen::MatrixXd x = npp.solve(jp.transpose() * jf);
  Reduced out;
  out.S = jf.transpose() * jf - (jp.transpose() * jf).transpose() * x;
  out.g = jf.transpose() * r - x.transpose() * (jp.transpose() * r);
  out.rss = r.squaredNorm();
  out.free = free;
  out.p_cov = npp.solve(Eigen::MatrixXd::Identity(jp.cols(), jp.cols()));
  out.X = x;
  return out;
}

/// The factors from one flight alone, iterated (Gauss-Newton, relinearised at each step) from
/// the one-step estimate: a flight far from the pool (5% stiffer) is beyond one linear step.
void refine_own(const Rocket& rocket, const PoolOptions& o, FlightData d, const std::array<bool, kNumParams>& fixed,
                Eigen::VectorXd& own, Eigen::MatrixXd& S) {
  const std::vector<int>& share = o.share;
  for (int it = 0; it < 6; ++it) {
    const std::vector<FlightData> one{d};
    const std::vector<Linearisation> lin = pool_detail::linearise(rocket, share, own, one, o.per_flight);
    // Joint step in p and F for this flight alone: p first via the Schur complement.
    const Reduced red = reduce(d, lin[0], fixed);
    const Eigen::LDLT<Eigen::MatrixXd> s(red.S);
    if (s.info() != Eigen::Success) return;
    const Eigen::VectorXd df = s.solve(red.g);
    own += df;
    // The parameters that fit best at the new factors (linear in p).
    const std::vector<Linearisation> lin2 = pool_detail::linearise(rocket, share, own, one, o.per_flight);
    const std::vector<int> free = pool_detail::free_columns(fixed, d.p.size());
    Eigen::MatrixXd a(d.y.size(), static_cast<Eigen::Index>(free.size()));
    for (std::size_t c = 0; c < free.size(); ++c)
      a.col(static_cast<Eigen::Index>(c)) = d.w.cwiseProduct(lin2[0].A0.col(free[c]));
    const Eigen::VectorXd rhs = d.w.cwiseProduct(d.y - lin2[0].A0 * d.p);
    const Eigen::VectorXd dp = (a.transpose() * a).ldlt().solve(a.transpose() * rhs);
    for (std::size_t c = 0; c < free.size(); ++c) d.p(free[c]) += dp(static_cast<Eigen::Index>(c));
    S = reduce(d, lin2[0], fixed).S;
    if (df.cwiseAbs().maxCoeff() < 1e-9) return;
  }
}

}  // namespace

Rocket PoolResult::pooled_rocket() const {
  Rocket r = rocket;
  for (const PoolShared& s : shared) {
    const int i = rocket_factor_index(s.name);
    r = scale_rocket_factor(r, i, s.value);
    r.tolerance[static_cast<std::size_t>(i)] = s.sigma / s.value;
  }
  return r;
}

namespace {

/// The first fit of every flight; the ones that fail go to out.failed.
std::vector<FlightData> first_fits(const std::vector<PoolInput>& inputs, const Rocket& rocket, const PoolOptions& o,
                                   PoolResult& out) {
  const TwoBodyModel nominal(rocket);
  std::vector<FlightData> data;
  for (const PoolInput& in : inputs) {
    PoolFlight f;
    f.path = in.path;
    try {
      data.push_back(first_fit(nominal, in.record, o, f));
      out.flights.push_back(std::move(f));
    } catch (const Error& e) {  // FitError, InputError, ModelError of one flight
      std::string message = e.what();
      if (message.rfind(in.path, 0) != 0) message = in.path + ": " + message;
      out.failed.emplace_back(in.path, message);
    }
  }
  if (data.size() < o.share.size()) {
    // The flights' own errors are not printed when the pool fails: name the first one.
    const std::string first = out.failed.empty() ? std::string() : " (first left out: " + out.failed.front().second + ")";
    throw FitError(fmt::format("pool: {} usable flight(s) cannot determine {} shared factor(s): need at least as many "
                               "flights as shared factors{}",
                               data.size(), o.share.size(), first));
  }
  return data;
}

/// A flight's channel noise re-estimated at the factors f_new (docs/pool.md §3, "Weights"): from
/// the residual of the flight's own best fit, its parameters and the shared factors both free
/// (one Gauss-Newton step from the pooled solution on the linearisation `lin` at f_ref), over
/// the channel's samples less its leverage, as the single fit estimates it (the MAD under a
/// robust loss). Not at the pooled factors themselves: a flight that disagrees would then carry
/// its disagreement as noise and hide from the homogeneity test. Returns the largest relative
/// change of a weight; a channel with a given sigma, or too few degrees of freedom, keeps its own.
double reestimate_weights(FlightData& d, const Linearisation& lin, const Eigen::VectorXd& f_ref,
                          const Eigen::VectorXd& f_new, const std::array<bool, kNumParams>& held, const PoolOptions& o,
                          PoolFlight& pf) {
  const auto K = static_cast<Eigen::Index>(lin.B.size());
  const std::vector<int> free = pool_detail::free_columns(held, d.p.size());
  const Eigen::Index n = d.y.size(), np = static_cast<Eigen::Index>(d.samples.pitch.size()), ny = n - np;
  Eigen::MatrixXd a = lin.A0;
  for (Eigen::Index k = 0; k < K; ++k) a += (f_new(k) - f_ref(k)) * lin.B[static_cast<std::size_t>(k)];
  Eigen::MatrixXd j(n, static_cast<Eigen::Index>(free.size()) + K);
  for (std::size_t c = 0; c < free.size(); ++c) j.col(static_cast<Eigen::Index>(c)) = d.w.cwiseProduct(a.col(free[c]));
  for (Eigen::Index k = 0; k < K; ++k)
    j.col(static_cast<Eigen::Index>(free.size()) + k) = d.w.cwiseProduct(lin.B[static_cast<std::size_t>(k)] * d.p);
  const Eigen::VectorXd r = d.w.cwiseProduct(d.y - a * d.p);  // whitened, data minus model
  // Under a robust loss the own step is the loss's (each row scaled by sqrt(rho'), as Ceres
  // does): a least-squares step would chase the outliers and spread them over every residual.
  const Eigen::VectorXd rows = pool_detail::robust_row_factors(d, lin, o.fit.loss);
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(rows.asDiagonal() * j);
  if (qr.rank() < j.cols()) return 0.0;  // this flight cannot tell its factors from its six: keep its weights
  const Eigen::VectorXd own = r - j * qr.solve(rows.cwiseProduct(r));
  const Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(n, j.cols());
  const Eigen::VectorXd leverage = q.rowwise().squaredNorm();
  const bool robust = o.fit.loss.kind != LossKind::kSquared;
  const std::optional<double> given[2] = {o.fit.pitch_noise_mrad, o.fit.yaw_noise_mrad};
  double* noise[2] = {&pf.pitch_noise_mrad, &pf.yaw_noise_mrad};
  // The shared factors' information by channel (the energy of their whitened columns): the
  // Satterthwaite degrees of freedom of a sum of the channels' estimated variances weighted so.
  const Eigen::MatrixXd jf = j.rightCols(K);
  double share[2] = {jf.topRows(np).squaredNorm(), jf.bottomRows(ny).squaredNorm()};
  const double total = share[0] + share[1];
  double change = 0.0, sum_a = 0.0, sum_a2_nu = 0.0;
  bool estimated = false;
  for (int ch = 0; ch < 2; ++ch) {
    const Eigen::Index first = ch == 0 ? 0 : np, count = ch == 0 ? np : ny;
    const double dof = static_cast<double>(count) - leverage.segment(first, count).sum();
    const double a = total > 0.0 ? share[ch] / total : 0.5;
    sum_a += a;
    if (given[ch] || count == 0 || dof < o.fit.min_channel_dof) continue;  // known: no term in sum_a2_nu
    estimated = true;
    sum_a2_nu += a * a / dof;
    const Eigen::VectorXd e = own.segment(first, count);
    const double scale = robust ? mad_scale(e) * std::sqrt(static_cast<double>(count) / dof)
                                : std::sqrt(e.squaredNorm() / dof);  // in units of the current sigma
    if (!(scale > 0.0) || !std::isfinite(scale)) continue;
    const double sigma = *noise[ch] * scale;
    change = std::max(change, std::abs(scale - 1.0));
    *noise[ch] = sigma;
    d.w.segment(first, count).setConstant(1.0 / sigma);
  }
  if (estimated && sum_a2_nu > 0.0) d.noise_dof = sum_a * sum_a / sum_a2_nu;
  return change;
}

/// With the weights re-estimated the loop is a fixed point of weights and estimates that
/// contracts by about half a round (3,000 GEM 8 flights: the largest weight change 0.22, 0.05,
/// 0.025, 0.012, 0.006, ...; the factors' step 1e-5, 1e-6, 9e-8, 2e-8, 7e-9): it stops when the
/// factors move by less than 1e-8 (a thousandth of the sigma of 10,000 flights) and no weight by
/// more than 1%, whose effect on the factors is of second order.
constexpr double kReweightedStep = 1e-8;
constexpr double kWeightTolerance = 1e-2;

/// Relinearise the influence functions at the new factors until they stop moving: the
/// linearised problem is exact at its reference point, so the fixed point is the solution.
/// The flights' weights are re-estimated at each new solution (reestimate_weights) until they
/// stop moving too: the first fits', made with the file's rocket, carry its error as noise, and
/// the flights that see a factor best are the ones that carry most, which drew the pooled
/// factor toward the file's value (-1.9 sigma at 1.003 over 400 GEM 8 flights, -3.4 at 1.01).
Eigen::VectorXd solve_shared(const Rocket& rocket, const PoolOptions& o, std::vector<FlightData>& data,
                             const Eigen::VectorXd& prior, const std::array<bool, kNumParams>& held, PoolResult& out,
                             Eigen::VectorXd f) {
  for (int outer = 0; outer < o.max_outer; ++outer) {
    const std::vector<Linearisation> lin = pool_detail::linearise(rocket, o.share, f, data, o.per_flight);
    const Eigen::VectorXd next = pool_detail::solve_linearised(data, lin, f, prior, held, o.fit.loss, o.threads,
                                                               out.solver_iterations);
    const double step = (next - f).cwiseAbs().maxCoeff();
    double reweighted = 0.0;
    if (o.reestimate_weights)
      for (std::size_t i = 0; i < data.size(); ++i)
        reweighted = std::max(reweighted, reestimate_weights(data[i], lin[i], f, next, held, o, out.flights[i]));
    f = next;
    out.outer_iterations = outer + 1;
    if (o.reestimate_weights ? step < kReweightedStep && reweighted < kWeightTolerance : step < 1e-10) break;
  }
  return f;
}

/// The simulations' relative tolerance: 1e-6, not diagnose's 1e-8. A pool needs a defect per
/// flight (10,000 GEM 8 flights: 5.9 s on 2 threads at 1e-6, 9.3 s at 1e-8), and the shift the
/// defects make differs by 3.5% of itself between the two (0.337 against 0.325 sigma there).
constexpr double kPoolDefectTolerance = 1e-6;

/// The defect (nonlinear simulation minus closed form, docs/diagnose.md §M "Large motion") of
/// each flight of `which` at its current parameters and the factors f, stacked as y (pitch rows,
/// then yaw); a flight the simulation refuses gets none (zeros). `jobs` threads: each flight's
/// defect is its own, so the result does not depend on them.
std::vector<Eigen::VectorXd> defects(const Rocket& rocket, const PoolOptions& o, const std::vector<FlightData>& data,
                                     const Eigen::VectorXd& f, const std::vector<std::size_t>& which) {
  const ExtendedModel model(pool_detail::rocket_at(rocket, o.share, f), o.per_flight);
  std::vector<Eigen::VectorXd> out(which.size());
  std::atomic<std::size_t> next{0};
  auto work = [&]() {
    // Each thread its own model: the extended model's caches are not shared across threads.
    const ExtendedModel local = model;
    for (std::size_t k = next++; k < which.size(); k = next++) {
      const FlightData& d = data[which[k]];
      Eigen::VectorXd v = Eigen::VectorXd::Zero(d.y.size());
      try {
        const LinearisationDefect def = linearisation_defect(local, d.p, d.samples, kPoolDefectTolerance);
        Eigen::Index row = 0;
        for (const double x : def.pitch_mrad) v(row++) = x;
        for (const double x : def.yaw_mrad) v(row++) = x;
      } catch (const Error&) {  // ModelError: samples the simulation refuses
        v.setZero();
      }
      out[k] = std::move(v);
    }
  };
  const int jobs = std::max(1, std::min<int>(o.defect_jobs, static_cast<int>(which.size())));
  std::vector<std::thread> threads;
  for (int t = 1; t < jobs; ++t) threads.emplace_back(work);
  work();
  for (std::thread& t : threads) t.join();
  return out;
}

/// Every flight's reduced system at the factors f. The linearisation is made and dropped here,
/// so that no more than one archive's worth of influence functions is held at a time.
std::vector<Reduced> reduce_all(const Rocket& rocket, const PoolOptions& o, const std::vector<FlightData>& data,
                                const Eigen::VectorXd& f, const std::array<bool, kNumParams>& held) {
  const std::vector<Linearisation> lin = pool_detail::linearise(rocket, o.share, f, data, o.per_flight);
  std::vector<Reduced> reduced;
  reduced.reserve(data.size());
  for (std::size_t i = 0; i < data.size(); ++i) reduced.push_back(reduce(data[i], lin[i], held, o.fit.loss));
  return reduced;
}

/// The shared factors' covariance: the inverse of the reduced system Ceres solved, sum_i S_i
/// plus the priors' information, at the solution.
void shared_covariance(const std::vector<Reduced>& reduced, const Eigen::VectorXd& prior, const Eigen::VectorXd& f,
                       PoolResult& out) {
  const Eigen::Index K = f.size();
  Eigen::MatrixXd info = Eigen::MatrixXd::Zero(K, K);
  for (const Reduced& r : reduced) info += r.S;
  for (Eigen::Index k = 0; k < K; ++k)
    if (prior(k) > 0.0) info(k, k) += 1.0 / (prior(k) * prior(k));
  out.covariance = info.ldlt().solve(Eigen::MatrixXd::Identity(K, K));
  out.correlation = Eigen::MatrixXd::Identity(K, K);
  for (Eigen::Index a = 0; a < K; ++a) {
    out.shared[static_cast<std::size_t>(a)].value = f(a);
    out.shared[static_cast<std::size_t>(a)].sigma = std::sqrt(out.covariance(a, a));
    for (Eigen::Index b = 0; b < K; ++b)
      if (a != b) out.correlation(a, b) = out.covariance(a, b) / std::sqrt(out.covariance(a, a) * out.covariance(b, b));
  }
}

/// A flight's per-flight effect parameters and their sigmas in the pooled problem: the p block
/// of the joint covariance, (Jp'Jp)^-1 + X C X' (Reduced).
void per_flight_estimates(const Reduced& r, const Eigen::VectorXd& p, const Eigen::MatrixXd& shared_cov, PoolFlight& pf) {
  const Eigen::Index m = p.size() - kNumParams;
  pf.effect = p.tail(m);
  pf.effect_sigma = Eigen::VectorXd::Zero(m);
  const Eigen::MatrixXd cov = r.p_cov + r.X * shared_cov * r.X.transpose();
  for (std::size_t c = 0; c < r.free.size(); ++c) {
    const int j = r.free[c];
    if (j >= kNumParams) pf.effect_sigma(j - kNumParams) = std::sqrt(cov(static_cast<Eigen::Index>(c), static_cast<Eigen::Index>(c)));
  }
}

/// Large motion (docs/pool.md §5): the closed form the pool fits is linear in each flight's
/// motion; the nonlinear two-body simulation is not, and the difference, second order in the
/// motion, is the same in sign from flight to flight, so it biases the shared factors by an
/// amount that does not fall with N while their sigma does (GEM 8 stiffness at 400 flights:
/// 2.3 sigma). The shift a correction would make is estimated from the defects of a few flights
/// (the reduced gradient of -W d_i, scaled to the archive); above the threshold (or with `on`)
/// every flight's data are replaced by data less its defect at the pooled solution. Returns
/// whether they were.
bool large_motion(const Rocket& rocket, const PoolOptions& o, std::vector<FlightData>& data,
                  const std::vector<Reduced>& reduced, const Eigen::VectorXd& f,
                  const std::array<bool, kNumParams>& held, PoolResult& out) {
  PoolLargeMotion& lm = out.large_motion;
  lm.mode = o.large_motion;
  const Eigen::Index K = f.size();
  lm.shift_sigma = Eigen::VectorXd::Zero(K);
  lm.estimated_shift_sigma = Eigen::VectorXd::Zero(K);
  if (o.large_motion == LargeMotionMode::kOff || data.empty()) return false;
  const std::size_t n = data.size();
  std::vector<std::size_t> which;
  if (o.large_motion == LargeMotionMode::kOn || n <= static_cast<std::size_t>(kPoolLargeMotionSample)) {
    for (std::size_t i = 0; i < n; ++i) which.push_back(i);
  } else {
    for (int k = 0; k < kPoolLargeMotionSample; ++k)
      which.push_back(static_cast<std::size_t>((2 * k + 1) * n / (2 * static_cast<std::size_t>(kPoolLargeMotionSample))));
  }
  std::vector<Eigen::VectorXd> d = defects(rocket, o, data, f, which);
  // The factors' move from data less the defect: sum_i g_i(-W d_i), through the reduced system.
  Eigen::VectorXd g = Eigen::VectorXd::Zero(K);
  lm.flights_checked = static_cast<int>(which.size());
  lm.defect_chi2 = 0.0;
  // Only the checked flights' influence functions: a whole archive's would cost as much memory
  // again as the pool itself (10,000 flights: 55 MB).
  std::vector<FlightData> checked;
  for (const std::size_t i : which) checked.push_back(data[i]);
  const std::vector<Linearisation> lin = pool_detail::linearise(rocket, o.share, f, checked, o.per_flight);
  for (std::size_t k = 0; k < which.size(); ++k) {
    const std::size_t i = which[k];
    FlightData moved = data[i];
    moved.y -= d[k];
    g += reduce(moved, lin[k], held, o.fit.loss).g - reduced[i].g;
    lm.defect_chi2 += data[i].w.cwiseProduct(d[k]).squaredNorm();
  }
  g *= static_cast<double>(n) / static_cast<double>(which.size());
  const Eigen::VectorXd shift = out.covariance * g;
  for (Eigen::Index k = 0; k < K; ++k)
    lm.estimated_shift_sigma(k) = shift(k) / out.shared[static_cast<std::size_t>(k)].sigma;
  const bool apply =
      o.large_motion == LargeMotionMode::kOn || lm.estimated_shift_sigma.cwiseAbs().maxCoeff() > kPoolLargeMotionShift;
  if (!apply) return false;
  if (which.size() < n) {
    which.clear();
    for (std::size_t i = 0; i < n; ++i) which.push_back(i);
    d = defects(rocket, o, data, f, which);
  }
  for (std::size_t i = 0; i < n; ++i) data[i].y -= d[i];
  lm.applied = true;
  return true;
}

/// Homogeneity: each flight's own factors against their information-weighted mean; the
/// flights' rows of the result.
void homogeneity(const Rocket& rocket, const PoolOptions& o, const std::vector<FlightData>& data,
                 const std::vector<Reduced>& reduced, const Eigen::VectorXd& f,
                 const std::array<bool, kNumParams>& held, PoolResult& out) {
  const Eigen::Index K = f.size();
  const TwoBodyModel pooled_model(pool_detail::rocket_at(rocket, o.share, f));
  std::vector<Eigen::VectorXd> own(data.size());
  std::vector<Eigen::MatrixXd> own_info(data.size());
  const double suspicious = stats::chi2_upper_quantile(0.05, static_cast<double>(K));
  Eigen::VectorXd weighted = Eigen::VectorXd::Zero(K);
  Eigen::MatrixXd info_own = Eigen::MatrixXd::Zero(K, K);
  for (std::size_t i = 0; i < data.size(); ++i) {
    const Reduced& r = reduced[i];
    own[i] = f + r.S.ldlt().solve(r.g);
    own_info[i] = r.S;
    const Eigen::VectorXd d = own[i] - f;
    if (d.dot(r.S * d) > suspicious) refine_own(rocket, o, data[i], held, own[i], own_info[i]);
    weighted += own_info[i] * own[i];
    info_own += own_info[i];
  }
  const Eigen::VectorXd mean = info_own.ldlt().solve(weighted);
  out.flag_chi2 = stats::chi2_upper_quantile(o.flag_level / static_cast<double>(data.size()), static_cast<double>(K));
  for (std::size_t i = 0; i < data.size(); ++i) {
    PoolFlight& pf = out.flights[i];
    const Eigen::VectorXd d = own[i] - mean;
    // S_i rests on the flight's estimated noise: its term is F(K, nu_i) K, not chi-square(K);
    // on the chi-square scale, so that the terms add and a flight is named at the level said
    // (homogeneous GEM 8 archives of 100 flights: chi2/dof 1.14 on average before, docs/pool.md §3).
    pf.chi2 = stats::chi2_equivalent_of_f(d.dot(own_info[i] * d), static_cast<double>(K), data[i].noise_dof);
    pf.own = own[i];
    pf.own_sigma = own_info[i].ldlt().solve(Eigen::MatrixXd::Identity(K, K)).diagonal().cwiseSqrt();
    pf.odd = pf.chi2 > out.flag_chi2;
    if (pf.odd) out.odd_flights.push_back(pf.path);
    out.homogeneity_chi2 += pf.chi2;
    pf.pooled = data[i].p.head<kNumParams>();
    per_flight_estimates(reduced[i], data[i].p, out.covariance, pf);
    pf.rms_mrad = std::sqrt(reduced[i].rss / static_cast<double>(data[i].y.size()));
    pf.pooled_rate_mrad_s =
        mallaunch(pooled_model, pf.pooled, Matrix6::Zero(), Eigen::Matrix2d::Zero()).magnitude_mrad_s;
  }
  out.homogeneity_dof = static_cast<int>(K) * (static_cast<int>(data.size()) - 1);
  out.homogeneity_p = out.homogeneity_dof > 0 ? stats::chi2_sf(out.homogeneity_chi2, out.homogeneity_dof) : 1.0;
}

}  // namespace

PoolResult pool_flights(const std::vector<PoolInput>& inputs, const Rocket& rocket, const std::string& rocket_source,
                        const PoolOptions& o) {
  check_share(o.share);
  check_per_flight(o.per_flight);
  const auto K = static_cast<Eigen::Index>(o.share.size());
  PoolResult out;
  out.rocket = rocket;
  out.rocket_source = rocket_source;
  out.linear_solver = "DENSE_SCHUR (flights eliminated first)";
  std::vector<Effect> catalog_order = o.per_flight;  // the extended model's order of the columns
  std::sort(catalog_order.begin(), catalog_order.end());
  for (const Effect e : catalog_order) out.per_flight.push_back(effect_info(e).name);
  out.per_flight_params = per_flight_param_names(rocket, o.per_flight);
  std::array<bool, kNumParams> held{};
  for (int j = 0; j < kNumParams; ++j) held[static_cast<std::size_t>(j)] = o.fit.fixed[static_cast<std::size_t>(j)].has_value();

  std::vector<FlightData> data = first_fits(inputs, rocket, o, out);
  Eigen::VectorXd prior = Eigen::VectorXd::Zero(K);
  for (Eigen::Index k = 0; k < K; ++k) {
    const auto factor = static_cast<std::size_t>(o.share[static_cast<std::size_t>(k)]);
    if (o.priors) prior(k) = rocket.tolerance[factor];
    out.shared.push_back({rocket_factor_names()[factor], 1.0, 0.0, prior(k)});
  }
  Eigen::VectorXd f = solve_shared(rocket, o, data, prior, held, out, Eigen::VectorXd::Ones(K));
  std::vector<Reduced> reduced = reduce_all(rocket, o, data, f, held);
  shared_covariance(reduced, prior, f, out);
  if (large_motion(rocket, o, data, reduced, f, held, out)) {
    const Eigen::VectorXd before = f;
    f = solve_shared(rocket, o, data, prior, held, out, f);
    reduced = reduce_all(rocket, o, data, f, held);
    shared_covariance(reduced, prior, f, out);
    for (Eigen::Index k = 0; k < K; ++k) out.large_motion.shift_sigma(k) = (f(k) - before(k)) / out.shared[static_cast<std::size_t>(k)].sigma;
  }
  homogeneity(rocket, o, data, reduced, f, held, out);
  return out;
}

}  // namespace lever
