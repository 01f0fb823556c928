// The fit-based data-quality checks (plausibility.hpp); criteria: docs/quality.md.
#include "lever/estimation/plausibility.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>
#include <cstdint>
#include <numbers>
#include <optional>

#include <Eigen/QR>
#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/model/rocket_fingerprint.hpp"
#include "lever/recent_cache.hpp"

namespace lever {
namespace {

/// The stacked linear problem of the six parameters: rows pitch then yaw, weighted 1/sigma of
/// the row's channel.
struct Problem {
  Eigen::MatrixXd H;
  Eigen::VectorXd y;
  Eigen::Index np = 0, ny = 0;
};

Problem stack(const TwoBodyModel& model, const FitSamples& samples) {
  Problem p;
  p.np = static_cast<Eigen::Index>(samples.pitch.size());
  p.ny = static_cast<Eigen::Index>(samples.yaw.size());
  p.H = stacked_influence(model, samples);
  p.y.resize(p.np + p.ny);
  for (Eigen::Index i = 0; i < p.np; ++i) p.y(i) = samples.pitch.value_mrad[static_cast<std::size_t>(i)];
  for (Eigen::Index i = 0; i < p.ny; ++i) p.y(p.np + i) = samples.yaw.value_mrad[static_cast<std::size_t>(i)];
  return p;
}

/// Residual of the least-squares solve with row weights w.
Eigen::VectorXd residual(const Eigen::MatrixXd& H, const Eigen::VectorXd& y, const Eigen::VectorXd& w) {
  const Eigen::MatrixXd A = w.asDiagonal() * H;
  const Eigen::VectorXd b = w.cwiseProduct(y);
  const Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
  return b - A * x;
}

Eigen::VectorXd weights(const Problem& p, double sp, double sy) {
  Eigen::VectorXd w(p.np + p.ny);
  w.head(p.np).setConstant(1.0 / sp);
  w.tail(p.ny).setConstant(1.0 / sy);
  return w;
}

double first_time(const FitSamples& s) {
  double t = std::numeric_limits<double>::infinity();
  if (s.pitch.size() > 0) t = std::min(t, s.pitch.time_ms.front());
  if (s.yaw.size() > 0) t = std::min(t, s.yaw.time_ms.front());
  return std::isfinite(t) ? t : 0.0;
}

/// Weighted RSS of the record fitted with the rocket's spin times `factor` (nullopt when that
/// spin gives no model).
std::optional<double> rss_with_spin(const TwoBodyModel& model, const FitSamples& samples, const Eigen::VectorXd& y,
                                    const Eigen::VectorXd& w, double factor) {
  Rocket r = model.rocket();
  r.spin_rate_rad_s *= factor;
  try {
    const TwoBodyModel m(r);
    return residual(stacked_influence(m, samples), y, w).squaredNorm();
  } catch (const ModelError&) {
    return std::nullopt;
  }
}

using CandidateModels = std::vector<std::optional<TwoBodyModel>>;

/// The models of the candidate spins, built once per rocket: every flight of an archive shares
/// them (a model costs about a third of the check).
std::shared_ptr<const CandidateModels> candidate_models(const Rocket& rocket, const std::vector<double>& factors) {
  static RecentCache<std::uint64_t, std::shared_ptr<const CandidateModels>, 4> recent;
  const std::uint64_t key = rocket_fingerprint(rocket);
  if (auto kept = recent.find(key)) return *kept;
  auto models = std::make_shared<CandidateModels>();
  for (const double f : factors) {
    Rocket r = rocket;
    r.spin_rate_rad_s *= f;
    try {
      models->emplace_back(std::in_place, r);
    } catch (const ModelError&) {
      models->emplace_back(std::nullopt);
    }
  }
  recent.remember(key, models);
  return models;
}

}  // namespace

std::vector<QualityFinding> fit_plausibility(const TwoBodyModel& model, const FitSamples& samples,
                                             double pitch_noise_mrad, double yaw_noise_mrad,
                                             const QualityLimits& quality, const PlausibilityLimits& limits) {
  std::vector<QualityFinding> out;
  const Problem p = stack(model, samples);
  const Eigen::Index N = p.np + p.ny;
  if (N <= kNumParams + 2) return out;
  const double t0 = first_time(samples);

  // 1. The noise level of each channel: the given sigma, or the residual rms with the channel's
  // share of the parameters taken from its degrees of freedom.
  const Eigen::VectorXd r0 = residual(p.H, p.y, Eigen::VectorXd::Ones(N));
  const auto channel_sigma = [&](Eigen::Index start, Eigen::Index n, double given) {
    if (given > 0.0) return given;
    if (n == 0) return 1.0;
    const double dof = static_cast<double>(n) * (1.0 - static_cast<double>(kNumParams) / static_cast<double>(N));
    return std::sqrt(r0.segment(start, n).squaredNorm() / std::max(dof, 1.0));
  };
  const double sp = channel_sigma(0, p.np, pitch_noise_mrad);
  const double sy = channel_sigma(p.np, p.ny, yaw_noise_mrad);
  const double dn = static_cast<double>(N);
  if (p.np > kNumParams / 2)
    if (auto f = check_noise_level("pitch", sp, static_cast<int>(p.np), t0, quality)) out.push_back(*f);
  if (p.ny > kNumParams / 2)
    if (auto f = check_noise_level("yaw", sy, static_cast<int>(p.ny), t0, quality)) out.push_back(*f);
  if (!(sp > 0.0) || !(sy > 0.0)) return out;  // an exact fit: nothing to compare
  const Eigen::VectorXd w = weights(p, sp, sy);
  const double rss = residual(p.H, p.y, w).squaredNorm();
  if (!(rss > 0.0)) return out;

  // 2. One channel inverted: only the spin couples the channels, so the mirror image of the
  // motion fits only a rocket spinning the other way.
  if (p.np > kNumParams && p.ny > kNumParams) {
    double best = rss;
    const char* which = nullptr;
    for (const char* channel : {"pitch", "yaw"}) {
      Eigen::VectorXd y = p.y;
      if (channel[0] == 'p') y.head(p.np) *= -1.0;
      else y.tail(p.ny) *= -1.0;
      const double r = residual(p.H, y, w).squaredNorm();
      if (r < best) {
        best = r;
        which = channel;
      }
    }
    const double stat = dn * std::log(rss / best);
    if (which != nullptr && stat > limits.sign_decisive) {
      QualityFinding f;
      f.kind = QualityKind::kSignContradicted;
      f.channel = which;
      f.t_ms = t0;
      f.n = static_cast<int>(which[0] == 'p' ? p.np : p.ny);
      f.detail = fmt::format(
          "the record fits decisively better with the {} channel inverted (residual sum of squares {:.3g} times "
          "smaller, N ln ratio {:.0f} > {:.0f}): a sign convention or cabling reversed? The rate's direction and size "
          "depend on it",
          which, rss / best, stat, limits.sign_decisive);
      out.push_back(std::move(f));
    }
  }

  // 3. The spin: the record refitted with the spin errors a rocket file has (a spin in Hz or in
  // rad/s taken for Hz, a factor 2, 3 or 4 either way); the best, when decisive, is refined by
  // golden section within 10% of it to name the spin the record prefers.
  if (limits.check_spin && model.rocket().spin_rate_rad_s != 0.0) {
    const double two_pi = 2.0 * std::numbers::pi;
    const std::vector<double> candidates = {1.0 / two_pi, 0.25, 1.0 / 3.0, 0.5, 2.0, 3.0, 4.0, two_pi};
    double f_best = 1.0, r_best = rss;
    const std::shared_ptr<const CandidateModels> models = candidate_models(model.rocket(), candidates);
    for (std::size_t k = 0; k < candidates.size(); ++k) {
      if (!(*models)[k]) continue;
      const double r = residual(stacked_influence(*(*models)[k], samples), p.y, w).squaredNorm();
      if (r < r_best) {
        r_best = r;
        f_best = candidates[k];
      }
    }
    if (f_best != 1.0 && dn * std::log(rss / r_best) > limits.spin_decisive) {
      const double g = (std::sqrt(5.0) - 1.0) / 2.0;
      const auto at = [&](double log_f) {
        return rss_with_spin(model, samples, p.y, w, std::exp(log_f)).value_or(std::numeric_limits<double>::infinity());
      };
      double a = std::log(f_best / 1.1), b = std::log(f_best * 1.1);
      double c = b - g * (b - a), d = a + g * (b - a);
      double rc = at(c), rd = at(d);
      for (int it = 0; it < 14; ++it) {
        if (rc < rd) {
          b = d;
          d = c;
          rd = rc;
          c = b - g * (b - a);
          rc = at(c);
        } else {
          a = c;
          c = d;
          rc = rd;
          d = a + g * (b - a);
          rd = at(d);
        }
      }
      for (const auto& [log_f, r] : {std::pair{c, rc}, std::pair{d, rd}}) {
        if (r < r_best) {
          r_best = r;
          f_best = std::exp(log_f);
        }
      }
    }
    const double stat = dn * std::log(rss / r_best);
    if (stat > limits.spin_decisive && (f_best > limits.spin_factor || f_best < 1.0 / limits.spin_factor)) {
      const double spin = model.rocket().spin_rate_rad_s;
      const bool hz = std::abs(std::log(f_best / (2.0 * std::numbers::pi))) < std::log(1.15);
      const bool per_hz = std::abs(std::log(f_best * 2.0 * std::numbers::pi)) < std::log(1.15);
      QualityFinding f;
      f.kind = QualityKind::kSpinContradicted;
      f.channel = "both";
      f.t_ms = t0;
      f.n = static_cast<int>(N);
      f.detail = fmt::format(
          "the record fits decisively better with a spin of {:.4g} rad/s, {:.3g} times the rocket file's {:.4g} rad/s "
          "(N ln ratio {:.0f} > {:.0f}): {}; C, the rate and the goal decision are computed with the file's spin",
          spin * f_best, f_best, spin, stat, limits.spin_decisive,
          hz       ? "the file's spin in Hz rather than rad/s?"
          : per_hz ? "the file's spin in rad/s where the flight's was given in Hz?"
                   : "the rocket file of another rocket, or a wrong spin?");
      out.push_back(std::move(f));
    }
  }
  return out;
}

bool DataQuality::has(QualityKind kind) const {
  return std::any_of(findings.begin(), findings.end(), [&](const QualityFinding& f) { return f.kind == kind; });
}

LeverRecord record_as_given(const LeverRecord& record) {
  LeverRecord r = record;
  for (Channel* c : {&r.pitch, &r.yaw}) {
    std::vector<std::size_t> order(c->time_ms.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return c->time_ms[a] < c->time_ms[b]; });
    Channel sorted;
    for (std::size_t i : order) {
      sorted.time_ms.push_back(c->time_ms[i]);
      sorted.value_mrad.push_back(c->value_mrad[i]);
      sorted.line.push_back(i < c->line.size() ? c->line[i] : 0);
    }
    *c = std::move(sorted);
  }
  return r;
}

}  // namespace lever
