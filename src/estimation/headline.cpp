// The headline under model uncertainty (headline.hpp; docs/diagnose.md §M).
#include "lever/estimation/headline.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>

#include <Eigen/Dense>

#include "lever/errors.hpp"
#include "lever/estimation/diagnosis.hpp"
#include "lever/estimation/extended_fit.hpp"
#include "lever/estimation/linearisation.hpp"
#include "lever/estimation/nonlinear_fit.hpp"
#include "lever/estimation/residual_tests.hpp"
#include "lever/estimation/stats.hpp"

namespace lever {

namespace {

// The source of each linear column of an extended model's momentum map.
std::vector<std::string> column_sources(const ExtendedModel& model) {
  std::vector<std::string> out;
  for (int c = 0; c < model.num_linear(); ++c) {
    const int e = model.params()[static_cast<std::size_t>(c)].effect;
    if (e < 0) {
      out.emplace_back("vibration");
    } else if (const EffectInfo& entry = effect_info(static_cast<Effect>(e)); entry.momentum) {
      out.push_back(entry.momentum_source);
    } else {
      out.emplace_back();  // its source is "none": no momentum
    }
  }
  return out;
}

const RateVector* find_source(const TransverseRate& t, const std::string& name) {
  for (const RateSource& s : t.sources)
    if (s.name == name) return &s.rate;
  return nullptr;
}

// The mixture of vectors v_i (covariances C_i) with weights w_i: mean sum w v, covariance
// sum w (C + (v - m)(v - m)').
RateVector mixture(const std::vector<double>& w, const std::vector<RateVector>& v) {
  Eigen::Vector2d m = Eigen::Vector2d::Zero();
  for (std::size_t i = 0; i < v.size(); ++i) m += w[i] * v[i].rate_mrad_s;
  Eigen::Matrix2d C = Eigen::Matrix2d::Zero();
  for (std::size_t i = 0; i < v.size(); ++i) {
    const Eigen::Vector2d d = v[i].rate_mrad_s - m;
    C += w[i] * (v[i].covariance + d * d.transpose());
  }
  return rate_vector(m, C);
}

std::vector<std::string> names_of(const std::vector<Effect>& effects, bool outliers) {
  std::vector<std::string> names;
  for (Effect e : effects) names.push_back(effect_info(e).name);
  if (outliers) names.emplace_back("outliers");
  return names;
}

// Every subset of `pool` with at most `size` members, the empty one first.
std::vector<std::vector<Effect>> subsets(const std::vector<Effect>& pool, std::size_t size) {
  std::vector<std::vector<Effect>> out = {{}};
  for (Effect e : pool) {
    const std::size_t n = out.size();
    for (std::size_t i = 0; i < n; ++i) {
      if (out[i].size() >= size) continue;
      std::vector<Effect> s = out[i];
      s.push_back(e);
      std::sort(s.begin(), s.end());
      out.push_back(std::move(s));
    }
  }
  return out;
}

}  // namespace

TransverseRate transverse_rate_of(const ExtendedModel& model, const ExtendedFit& fit, const Eigen::MatrixXd* covariance) {
  const int nlin = model.num_linear();
  const Eigen::MatrixXd& cov = covariance ? *covariance : fit.covariance;
  return transverse_rate(model.transverse_rate_map(), fit.theta.head(nlin), cov.topLeftCorner(nlin, nlin),
                         column_sources(model));
}

double residual_inflation(const ExtendedFit& fit) {
  double sum = 0.0, weight = 0.0;
  for (const std::vector<double>* r : {&fit.pitch_residual_mrad, &fit.yaw_residual_mrad}) {
    if (r->size() < 2) continue;
    sum += static_cast<double>(r->size()) * stats::bartlett_inflation(stats::coloured_lags(*r));
    weight += static_cast<double>(r->size());
  }
  return weight > 0.0 ? std::max(1.0, sum / weight) : 1.0;
}

Eigen::MatrixXd coloured_covariance(const ExtendedModel& model, const FitSamples& samples, const ExtendedFit& fit) {
  const Eigen::MatrixXd J = extended_jacobian(model, samples, fit.theta);
  const Eigen::Index p = J.cols();
  const Eigen::MatrixXd bread = (J.transpose() * J).completeOrthogonalDecomposition().pseudoInverse();
  Eigen::MatrixXd middle = Eigen::MatrixXd::Zero(p, p);
  const double dof_factor = fit.n > fit.p ? static_cast<double>(fit.n) / (fit.n - fit.p) : 1.0;
  Eigen::Index first = 0;
  for (const std::vector<double>* r : {&fit.pitch_residual_mrad, &fit.yaw_residual_mrad}) {
    const auto n = static_cast<int>(r->size());
    if (n == 0) continue;
    // Bartlett-weighted (Newey-West), so the middle term is positive semi-definite whatever
    // the sample autocorrelation.
    const std::vector<double> R = stats::lag_covariances(stats::coloured_lags(*r), dof_factor, /*bartlett=*/true);
    middle += stats::toeplitz_quadratic_forms(R, J.middleRows(first, n));
    first += n;
  }
  Eigen::MatrixXd cov = bread * middle * bread;
  // Never below the white sigma, keeping the coloured correlations (D C D, as lever-fit does).
  Eigen::VectorXd d = Eigen::VectorXd::Ones(p);
  for (Eigen::Index j = 0; j < p; ++j) {
    const double cw = fit.covariance(j, j), cc = cov(j, j);
    d(j) = cc > 0.0 ? std::max(1.0, std::sqrt(cw / cc)) : 1.0;
  }
  cov = d.asDiagonal() * cov * d.asDiagonal();
  for (Eigen::Index j = 0; j < p; ++j) {
    if (!(cov(j, j) > 0.0)) {
      cov.row(j).setZero();
      cov.col(j).setZero();
      cov(j, j) = fit.covariance(j, j);
    }
  }
  return cov;
}

Headline average_headline(std::vector<ModelHeadline> models, bool incomplete_model) {
  Headline h;
  h.incomplete_model = incomplete_model;
  if (models.empty()) return h;
  std::stable_sort(models.begin(), models.end(),
                   [](const auto& a, const auto& b) { return a.evidence_bic < b.evidence_bic; });
  const double best = models.front().evidence_bic;
  std::erase_if(models, [&](const ModelHeadline& m) { return !(m.evidence_bic - best <= kCredibleBic); });
  double sum = 0.0;
  for (ModelHeadline& m : models) sum += (m.weight = std::exp(-0.5 * (m.evidence_bic - best)));
  std::vector<double> w;
  for (ModelHeadline& m : models) w.push_back(m.weight /= sum);

  std::vector<double> tmu, tsg;
  std::vector<RateVector> totals;
  for (const ModelHeadline& m : models) {
    tmu.push_back(m.total.total.magnitude_mrad_s);
    tsg.push_back(m.total.total.sigma_mrad_s);
    totals.push_back(m.total.total);
  }
  h.total = mixture(w, totals);
  h.total_rate_mrad_s = h.total.magnitude_mrad_s;
  h.total_sigma_mrad_s = h.total.sigma_mrad_s;
  // Sources in the order the models first name them (vibration first: every model has it).
  std::vector<std::string> names;
  for (const ModelHeadline& m : models)
    for (const RateSource& s : m.total.sources)
      if (std::find(names.begin(), names.end(), s.name) == names.end()) names.push_back(s.name);
  for (const std::string& name : names) {
    std::vector<RateVector> v;
    for (const ModelHeadline& m : models) {
      const RateVector* s = find_source(m.total, name);
      v.push_back(s ? *s : RateVector{});
    }
    h.sources.push_back({name, mixture(w, v)});
  }
  // Looked up in h.sources itself: a pointer into a temporary TransverseRate would dangle.
  const auto vib = std::find_if(h.sources.begin(), h.sources.end(), [](const RateSource& s) { return s.name == "vibration"; });
  if (vib != h.sources.end()) {
    h.rate_mrad_s = vib->rate.magnitude_mrad_s;
    h.rate_sigma_mrad_s = vib->rate.sigma_mrad_s;
  }
  for (std::size_t i = 0; i < models.size(); ++i) {
    for (std::size_t j = i + 1; j < models.size(); ++j) {
      const double gap = std::abs(tmu[i] - tmu[j]);
      if (gap > std::hypot(tsg[i], tsg[j])) h.determined = false;
    }
  }
  h.models = std::move(models);
  return h;
}

namespace {

// The base model's entry: lever-fit's own fit of the same samples (weighted by channel, its
// coloured sigma when its whiteness test rejects), so that diagnose and lever-fit agree when
// nothing is named. The extended base fit when that fit fails or refuses the samples (after
// outliers are left out a channel may hold too few for lever-fit's identifiability rule).
ModelHeadline base_headline(const Rocket& rocket, const DiagnoseResult& result, bool incomplete) {
  const ExtendedFit& base = result.steps.front().fit;
  ModelHeadline m;
  m.names = names_of({}, !result.outliers.empty());
  try {
    const TwoBodyModel& model = *shared_two_body_model(rocket);
    const FitResult f = fit(model, result.samples_used);
    const Mallaunch ml = mallaunch(model, f.value, f.covariance);
    m.total = ml.total;
    m.coloured = f.coloured_headline;
  } catch (const Error&) {  // FitError, or the sample check's InputError / ModelError
    const ExtendedModel model(rocket, {});
    if (incomplete) {
      const Eigen::MatrixXd cov = coloured_covariance(model, result.samples_used, base);
      m.total = transverse_rate_of(model, base, &cov);
      m.coloured = true;
    } else {
      m.total = transverse_rate_of(model, base);
    }
  }
  m.vibration = m.total.total;
  return m;
}

// Large motion (docs/diagnose.md §M): the closed form's own error at a model's estimate as a
// chi-square; 0 when the simulation refuses the samples.
double large_motion_chi2(const ExtendedModel& model, const ExtendedFit& fit, const FitSamples& samples) {
  try {
    return linearisation_defect(model, fit.theta, samples).chi2(fit.noise_mrad);
  } catch (const Error&) {  // ModelError: samples the simulation refuses
    return 0.0;
  }
}

// Scored against the simulation, a model's momentum is the simulation's too: the closed form's
// linear map is off by the large motion's second-order terms (5e-4 of the total at 40 mrad of
// imbalance on GEM 7 at half spin, 3,000 times a noise-free record's sigma). The difference is a
// source of its own, `large_motion`, so that the sources still add up to the total; the
// covariance stays the linear map's (the sensitivities differ at second order only). Unchanged
// when the simulation fails at theta.
void add_large_motion_source(const ExtendedModel& model, const ExtendedFit& fit, TransverseRate& rate) {
  Eigen::Vector2d h;
  try {
    h = nonlinear_transverse_rate_mrad_s(model, fit.theta);
  } catch (const Error&) {
    return;
  }
  if (!h.allFinite()) return;
  rate.sources.push_back({"large_motion", rate_vector(h - rate.total.rate_mrad_s, Eigen::Matrix2d::Zero())});
  rate.total = rate_vector(h, rate.total.covariance);
}

/// One candidate of the credible set with its closed-form fit.
struct Candidate {
  std::vector<Effect> set;
  ExtendedModel model;
  ExtendedFit fit;
};

/// The momentum sets of the selection's model (docs/diagnose.md §M, "Momentum carriers"): with
/// S every non-empty set of the catalog's momentum carriers it lacks, the model plus S, and the
/// model with S in place of each one of its other effects (a look-alike of §L that carries no
/// momentum: sensor_bias for an imbalance with a launcher rate against it); at most 3 + 3 k
/// sets for k effects.
std::vector<std::vector<Effect>> momentum_sets(const std::vector<Effect>& chosen) {
  std::vector<Effect> carriers;
  for (const EffectInfo& e : effect_catalog())
    if (e.momentum && std::find(chosen.begin(), chosen.end(), e.effect) == chosen.end()) carriers.push_back(e.effect);
  std::vector<std::vector<Effect>> out;
  const auto add = [&](std::vector<Effect> set) {
    std::sort(set.begin(), set.end());
    if (std::find(out.begin(), out.end(), set) == out.end()) out.push_back(std::move(set));
  };
  for (std::size_t mask = 1; mask < (std::size_t{1} << carriers.size()); ++mask) {
    std::vector<Effect> s;
    for (std::size_t k = 0; k < carriers.size(); ++k)
      if (mask & (std::size_t{1} << k)) s.push_back(carriers[k]);
    std::vector<Effect> plus = chosen;
    plus.insert(plus.end(), s.begin(), s.end());
    add(plus);
    for (Effect x : chosen) {
      if (effect_info(x).momentum) continue;
      std::vector<Effect> swapped = s;
      for (Effect y : chosen)
        if (y != x) swapped.push_back(y);
      add(swapped);
    }
  }
  return out;
}

/// The last selection round's fit of `set` where `set` is the selection's model plus one effect
/// and that round ran on the samples and from the fit the headline starts from (no outlier step
/// after it): the same model, data and start give the same fit, so it is not made twice (a
/// time-varying model's fit is most of a diagnosis' cost). nullptr otherwise.
const ExtendedFit* last_round_fit(const DiagnoseResult& result, const std::vector<Effect>& chosen,
                                  const std::vector<Effect>& set) {
  if (set.size() != chosen.size() + 1 || result.rejected_fits.size() != result.rejected.size()) return nullptr;
  if (result.steps.back().added && is_data_defect(*result.steps.back().added)) return nullptr;
  for (std::size_t i = 0; i < result.rejected.size(); ++i) {
    std::vector<Effect> tried = chosen;
    tried.push_back(result.rejected[i].effect);
    std::sort(tried.begin(), tried.end());
    const ExtendedFit& f = result.rejected_fits[i];
    if (tried == set && std::isfinite(result.rejected[i].rss) && f.n == result.final_step().fit.n) return &f;
  }
  return nullptr;
}

/// The effects whose subsets are scored for the headline: the selection's, and the others that
/// were significant in some round, closest in BIC to that round's best first, at most
/// kHeadlinePool in all. Every subset up to the selection's size is a candidate, so the pool's
/// size sets the stage's cost: 2^5 sets at most, where an unbounded pool of the catalog's 11
/// could reach 232 candidates of three effects, each a fit and a simulation (or more, under
/// large motion). A member ranked sixth was at least five others' BIC worse in its best round.
std::vector<Effect> headline_pool(const DiagnoseResult& result, const std::vector<Effect>& chosen) {
  std::vector<std::pair<double, Effect>> others;  // (best BIC gap to its round's best, effect)
  for (const DiagnoseStep& s : result.steps) {
    double best = std::numeric_limits<double>::infinity();
    for (const CandidateTest& c : s.candidates) best = std::min(best, c.bic);
    for (const CandidateTest& c : s.candidates) {
      if (!c.significant || std::find(chosen.begin(), chosen.end(), c.effect) != chosen.end()) continue;
      auto it = std::find_if(others.begin(), others.end(), [&](const auto& o) { return o.second == c.effect; });
      if (it == others.end()) others.emplace_back(c.bic - best, c.effect);
      else it->first = std::min(it->first, c.bic - best);
    }
  }
  std::stable_sort(others.begin(), others.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<Effect> pool = chosen;
  for (const auto& o : others)
    if (pool.size() < kHeadlinePool) pool.push_back(o.second);
  std::sort(pool.begin(), pool.end());
  return pool;
}

/// A candidate's fit against the nonlinear simulation (docs/diagnose.md §M, "Large motion"):
/// the defect correction where it settles within the noise; else, for the kNonlinearFits
/// candidates that the simulation scores best at their start, the output-error fit on the
/// simulation itself, and for the rest the start (the corrected or the closed-form estimate,
/// whichever the simulation fits better) scored by the simulation's own residual there: an
/// upper bound of their RSS, so never a weight they would not earn. When the simulation cannot
/// be evaluated at all, the closed-form fit, marked unresolved: the candidate is kept (a
/// correction step never drops a model).
struct LargeMotionFit {
  ExtendedFit fit;
  bool settled = false;     ///< the defect correction carried it
  bool nonlinear = false;   ///< scored on the output-error fit
  bool unresolved = false;  ///< no nonlinear score: the closed form's, with its error
  double start_rss = std::numeric_limits<double>::infinity();  ///< the simulation's RSS at the start
};

// The simulation's RSS at theta (infinite when it refuses theta).
double simulated_rss(const ExtendedModel& model, const Eigen::VectorXd& theta, const FitSamples& samples) {
  Eigen::VectorXd p, y;
  try {
    nonlinear_predict(model, theta, samples, p, y);
  } catch (const Error&) {
    return std::numeric_limits<double>::infinity();
  }
  double rss = 0.0;
  for (Eigen::Index i = 0; i < p.size(); ++i) rss += std::pow(p(i) - samples.pitch.value_mrad[static_cast<std::size_t>(i)], 2);
  for (Eigen::Index i = 0; i < y.size(); ++i) rss += std::pow(y(i) - samples.yaw.value_mrad[static_cast<std::size_t>(i)], 2);
  return std::isfinite(rss) ? rss : std::numeric_limits<double>::infinity();
}

// `fit` rescored by an RSS of the same model on the same samples: noise, covariance and BIC.
void rescore(ExtendedFit& fit, double rss) {
  const double scale = rss / fit.rss;
  fit.rss = rss;
  fit.noise_mrad = std::sqrt(rss / (fit.n - fit.p));
  fit.covariance *= scale;
  fit.sigma = fit.covariance.diagonal().cwiseSqrt();
  fit.bic = residual_tests::bic(rss, fit.p, fit.n);
}

LargeMotionFit large_motion_start(const ExtendedModel& model, const ExtendedFit& closed, const FitSamples& samples) {
  DefectCorrection corrected = correct_for_large_motion(model, closed, samples);
  LargeMotionFit out;
  if (corrected.carried) {
    out.fit = std::move(corrected.fit);
    out.settled = true;
    return out;
  }
  const double rss_closed = simulated_rss(model, closed.theta, samples);
  const double rss_corrected = simulated_rss(model, corrected.fit.theta, samples);
  out.fit = rss_corrected < rss_closed ? std::move(corrected.fit) : closed;
  out.start_rss = std::min(rss_closed, rss_corrected);
  if (std::isfinite(out.start_rss)) rescore(out.fit, out.start_rss);
  else out.unresolved = true;
  return out;
}

void finish_large_motion(const ExtendedModel& model, LargeMotionFit& lm, const FitSamples& samples) {
  try {
    ExtendedFit f = fit_nonlinear(model, samples, lm.fit.theta);
    if (f.rss <= lm.fit.rss) lm.fit = std::move(f);
    lm.nonlinear = true;
  } catch (const Error&) {  // FitError, ModelError: the start's score stands
  }
}

/// Every candidate scored against the simulation: the defect correction, and for the
/// kNonlinearFits best-scoring candidates it does not carry, the output-error fit.
std::vector<LargeMotionFit> large_motion_stage(const std::vector<Candidate>& candidates, const FitSamples& samples,
                                               int& nonlinear_fits) {
  std::vector<LargeMotionFit> large(candidates.size());
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    large[i] = large_motion_start(candidates[i].model, candidates[i].fit, samples);
    if (!large[i].settled && !large[i].unresolved) order.push_back(i);
  }
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return large[a].fit.bic < large[b].fit.bic; });
  for (std::size_t k = 0; k < std::min(order.size(), kNonlinearFits); ++k) {
    finish_large_motion(candidates[order[k]].model, large[order[k]], samples);
    nonlinear_fits += large[order[k]].nonlinear;
  }
  return large;
}

/// A total every reading of the record allows: the mixture's sigma widened to reach each
/// covered model's total, the vector's and the magnitude's alike so that every view shows one
/// number; `undetermined`: the record is then not determined (an unresolved candidate), else it
/// keeps average_headline's verdict (a credible equivalent).
void cover(Headline& h, const std::vector<ModelHeadline>& covered, bool undetermined = true) {
  for (const ModelHeadline& m : covered) {
    if (undetermined) h.determined = false;
    // A reading that fits as well and moves the total beyond both sigmas: not determined, the
    // rule for two credible models (average_headline).
    if ((m.cover_reason == CoverReason::kUnseen || m.cover_reason == CoverReason::kLookalike) && !h.models.empty() &&
        std::abs(m.total.total.magnitude_mrad_s - h.models.front().total.total.magnitude_mrad_s) >
            std::hypot(m.total.total.sigma_mrad_s, h.models.front().total.total.sigma_mrad_s))
      h.determined = false;
    h.total_sigma_mrad_s = std::max(h.total_sigma_mrad_s, std::abs(m.total.total.magnitude_mrad_s - h.total_rate_mrad_s));
    h.rate_sigma_mrad_s = std::max(h.rate_sigma_mrad_s, std::abs(m.vibration.magnitude_mrad_s - h.rate_mrad_s));
    const bool credible = std::any_of(h.models.begin(), h.models.end(), [&](const ModelHeadline& c) { return c.effects == m.effects; });
    if (!credible) h.covered.push_back(m);  // an unresolved candidate may also be in the window
  }
  h.total.sigma_mrad_s = h.total_sigma_mrad_s;
  for (RateSource& s : h.sources)
    if (s.name == "vibration") s.rate.sigma_mrad_s = h.rate_sigma_mrad_s;
}

}  // namespace

GoalAssessment headline_goal(const Headline& headline, const GoalSpec& spec) {
  std::vector<stats::PlanarEstimate> totals;
  for (const ModelHeadline& m : headline.models)
    totals.push_back({m.total.total.rate_mrad_s, m.total.total.covariance, m.weight});
  // A covered model counts as likely as the best: the record cannot tell it from the best. An
  // unseen reading and a look-alike have their own evidence, a fit of the same samples: the
  // weight is the best's times the Bayes factor (an unseen reading's within e of the best's by
  // construction), so that the dozen of them a record may have do not outweigh the credible set.
  const double best = headline.models.empty() ? 1.0 : headline.models.front().weight;
  const double best_evidence = headline.models.empty() ? 0.0 : headline.models.front().evidence_bic;
  for (const ModelHeadline& m : headline.covered) {
    const bool own_evidence = m.cover_reason == CoverReason::kUnseen || m.cover_reason == CoverReason::kLookalike;
    const double w = own_evidence ? best * std::exp(-0.5 * (m.evidence_bic - best_evidence)) : best;
    totals.push_back({m.total.total.rate_mrad_s, m.total.total.covariance, w});
  }
  return assess_goal(totals, spec);
}

Headline diagnose_headline(const Rocket& rocket, const DiagnoseResult& result, const DiagnoseOptions& options) {
  const bool incomplete = result.verdict == Verdict::kUnexplained;
  const ExtendedFit& last = result.final_step().fit;
  std::vector<Effect> chosen;
  for (const DiagnoseStep& s : result.steps)
    if (s.added && !is_data_defect(*s.added)) chosen.push_back(*s.added);
  std::sort(chosen.begin(), chosen.end());
  // The subsets of the capped pool (headline_pool), and the momentum sets below: at most 26 + 12
  // candidates for three effects, each a closed-form fit and, under large motion, simulations.
  // Every significant effect's subsets (174 candidates on an imbalance record with ten
  // significant effects, 9.7 s of its 11.9 s) gave the same coverage table to the record once
  // the momentum sets were in (docs/performance.md).
  const std::vector<Effect> pool = headline_pool(result, chosen);
  // The samples the final model used: every model is scored on the same data.
  const ExtendedFit* base_on_used = nullptr;
  for (const DiagnoseStep& s : result.steps)
    if (s.fit.effects.empty() && s.fit.n == last.n) base_on_used = &s.fit;
  const double kappa = incomplete ? residual_inflation(last) : 1.0;
  // A coloured residual carries the evidence of fewer independent samples: n / kappa.
  const auto evidence_bic = [&](const ExtendedFit& f) {
    const double n_eff = f.n / kappa;
    return incomplete ? n_eff * std::log(f.rss / f.n) + f.p * std::log(n_eff) : f.bic;
  };
  const auto model_headline = [&](const std::vector<Effect>& set, const ExtendedModel& model, const ExtendedFit& f,
                                  bool large_motion) {
    ModelHeadline m;
    m.effects = set;
    m.names = names_of(set, !result.outliers.empty());
    if (incomplete) {
      const Eigen::MatrixXd cov = coloured_covariance(model, result.samples_used, f);
      m.total = transverse_rate_of(model, f, &cov);
      m.coloured = true;
    } else {
      m.total = transverse_rate_of(model, f);
    }
    if (large_motion) add_large_motion_source(model, f, m.total);
    const RateVector* vib = find_source(m.total, "vibration");
    m.vibration = vib ? *vib : RateVector{};
    return m;
  };
  // Every candidate fitted by the closed form first; then the large-motion check on each at its
  // own estimate. Above kLargeMotionChi2 on any of them, every candidate is scored against the
  // nonlinear simulation: a model that carries a large motion (an imbalance of tens of mrad) is
  // otherwise scored with the closed form's error in its residual, and loses to a look-alike
  // that carries none (docs/diagnose.md §M, "Large motion"). Nothing named: lever-fit's own fit.
  std::vector<Candidate> candidates;
  double defect_chi2 = 0.0;
  for (const std::vector<Effect>& set : subsets(pool, chosen.size())) {
    Candidate c{set, ExtendedModel(rocket, set), {}};
    if (set == chosen) {
      c.fit = last;
    } else if (set.empty() && base_on_used) {
      c.fit = *base_on_used;
    } else {
      try {
        c.fit = fit_extended(c.model, result.samples_used, carry_over(last, c.model));
      } catch (const FitError&) {
        continue;
      }
      // A model that needs an implausible value is no credible explanation (docs/diagnose.md
      // "Physical ranges").
      if (range_refusal(c.fit.params, c.fit.theta)) continue;
    }
    if (!chosen.empty()) defect_chi2 = std::max(defect_chi2, large_motion_chi2(c.model, c.fit, result.samples_used));
    candidates.push_back(std::move(c));
  }
  // The momentum carriers the selection left out, added to its model or in place of one of
  // its effects: their momentum is the headline's, and a carrier the closed form cannot see (a
  // large imbalance absorbed into the misalignment and a stiffness, or an imbalance with a
  // launcher rate against it that looks like a sensor bias) must still be scored, here and
  // against the simulation, rather than counted as zero (docs/diagnose.md §M, "Momentum
  // carriers"). Nothing named, the base model is lever-fit's own fit, and a carrier joins only
  // where the evidence itself prefers it to the base (a lower BIC, though the selection's split
  // F-test did not name it).
  const double base_bic = base_on_used ? base_on_used->bic : std::numeric_limits<double>::infinity();
  for (const std::vector<Effect>& set : momentum_sets(chosen)) {
    if (std::any_of(candidates.begin(), candidates.end(), [&](const Candidate& c) { return c.set == set; })) continue;
    Candidate c{set, ExtendedModel(rocket, set), {}};
    if (const ExtendedFit* tried = last_round_fit(result, chosen, set)) {
      c.fit = *tried;
    } else {
      try {
        c.fit = fit_extended(c.model, result.samples_used, carry_over(last, c.model));
      } catch (const FitError&) {
        continue;
      }
    }
    if (range_refusal(c.fit.params, c.fit.theta)) continue;
    if (chosen.empty() && !(c.fit.bic < base_bic)) continue;
    defect_chi2 = std::max(defect_chi2, large_motion_chi2(c.model, c.fit, result.samples_used));
    candidates.push_back(std::move(c));
  }
  const bool correct = defect_chi2 > kLargeMotionChi2;
  double closed_best = std::numeric_limits<double>::infinity();
  for (const Candidate& c : candidates) closed_best = std::min(closed_best, c.fit.bic);
  double selected_bic = std::numeric_limits<double>::quiet_NaN();
  std::vector<ModelHeadline> models, unresolved;
  int nonlinear_fits = 0;
  const std::vector<LargeMotionFit> large =
      correct ? large_motion_stage(candidates, result.samples_used, nonlinear_fits) : std::vector<LargeMotionFit>{};
  for (std::size_t ci = 0; ci < candidates.size(); ++ci) {
    const Candidate& c = candidates[ci];
    const std::vector<Effect>& set = c.set;
    const ExtendedModel& model = c.model;
    const ExtendedFit* f = correct ? &large[ci].fit : &c.fit;
    // Unresolved and credible by the closed form's own score: its total must be covered.
    const bool is_unresolved = correct && large[ci].unresolved && c.fit.bic - closed_best <= kCredibleBic;
    ModelHeadline m = set.empty() && !correct ? base_headline(rocket, result, incomplete)
                                              : model_headline(set, model, *f, correct);
    m.bic = f->bic;
    if (set == chosen) selected_bic = f->bic;
    m.evidence_bic = evidence_bic(*f);
    if (is_unresolved) {
      unresolved.push_back(m);
      unresolved.back().cover_reason = CoverReason::kUnscored;
    }
    models.push_back(std::move(m));
  }
  // The candidates' closed-form evidence, by set: the look-alikes below are judged on it.
  std::vector<double> closed_evidence;
  for (const Candidate& c : candidates) closed_evidence.push_back(evidence_bic(c.fit));
  const double closed_best_evidence =
      closed_evidence.empty() ? 0.0 : *std::min_element(closed_evidence.begin(), closed_evidence.end());
  Headline h = average_headline(std::move(models), incomplete);
  cover(h, unresolved);
  // A look-alike the correction step parted from a credible model: by the closed form the
  // record cannot tell the two apart (evidence within kEquivalentBic), and under large motion the
  // simulation's score differs by the closed form's own error. On a GEM 8 record at half spin
  // with an imbalance and a launcher rate against it, sensor_bias + launcher_rate, sensor_bias +
  // dynamic_imbalance and the truth fit alike (RSS 0.6666 each); the simulation scores the truth
  // 2.7 worse than the first, 7.9 from the best, and its total (124 mrad/s) 56 beyond the
  // headline's. Such a set is never dropped by the correction step: the sigma reaches its total
  // (docs/diagnose.md §M, "Large motion").
  std::vector<ModelHeadline> lookalikes;
  if (correct) {
    for (std::size_t ci = 0; ci < candidates.size(); ++ci) {
      const Candidate& c = candidates[ci];
      const auto in_set = [&](const std::vector<Effect>& set) {
        return std::any_of(h.models.begin(), h.models.end(), [&](const ModelHeadline& m) { return m.effects == set; });
      };
      if (in_set(c.set) || large[ci].unresolved || closed_evidence[ci] - closed_best_evidence > kCredibleBic) continue;
      bool twin = false;
      for (std::size_t cj = 0; cj < candidates.size() && !twin; ++cj)
        twin = cj != ci && in_set(candidates[cj].set) &&
               std::abs(closed_evidence[ci] - closed_evidence[cj]) < kEquivalentBic;
      if (!twin) continue;
      ModelHeadline m = model_headline(c.set, c.model, large[ci].fit, true);
      m.bic = large[ci].fit.bic;
      m.evidence_bic = evidence_bic(large[ci].fit);
      m.cover_reason = CoverReason::kLookalike;
      lookalikes.push_back(std::move(m));
    }
  }
  cover(h, lookalikes, /*undetermined=*/false);
  // A reading the record prefers though an estimate of it is implausible (a channel reading
  // 2.6x the other wants a gain difference of 0.45, beyond the range's 0.3; a record that starts
  // 30 ms after EOG wants an offset twice the range): no explanation, but the record cannot rule
  // its total out either. The refused candidate's own fit (its round's model plus the effect),
  // where it fitted the samples the headline scores and its evidence is within kEquivalentBic of
  // the best credible model's or better: the sigma reaches its total and the record is not
  // determined (docs/diagnose.md "Physical ranges"). Scored by the closed form: a value beyond
  // its range is beyond what the simulation stage is checked for as well.
  std::vector<ModelHeadline> refused;
  if (!h.models.empty()) {
    for (const DiagnoseResult::RefusedReading& r : result.refused_readings) {
      if (r.fit.n != last.n || evidence_bic(r.fit) - h.models.front().evidence_bic >= kEquivalentBic) continue;
      ModelHeadline m = model_headline(r.effects, ExtendedModel(rocket, r.effects), r.fit, false);
      m.bic = r.fit.bic;
      m.evidence_bic = evidence_bic(r.fit);
      m.cover_reason = CoverReason::kRefused;
      refused.push_back(std::move(m));
    }
  }
  cover(h, refused);
  // A credible model the record cannot tell from the best (§L's equivalence: BIC within
  // kEquivalentBic, a Bayes factor below e) is reached by the sigma whatever its weight: exact
  // look-alikes (sensor_bias, launcher_rate and dynamic_imbalance on a slowly spinning rocket:
  // any two fit alike) may carry totals tens of mrad/s apart.
  std::vector<ModelHeadline> equivalent;
  for (const ModelHeadline& m : h.models)
    if (m.evidence_bic - h.models.front().evidence_bic < kEquivalentBic) equivalent.push_back(m);
  cover(h, equivalent, /*undetermined=*/false);
  // An effect the last round tried and did not name, whose fit the record cannot tell from the
  // best (evidence within kEquivalentBic): a lever's axis skew of 168 mrad on a GEM 7 record is
  // below its detection limit there (155 mrad at 90% power), fits 1.0 in BIC from the base and
  // moves the total by 3%, 13 times the base's sigma. No explanation, since the selection's test
  // did not name it, but a reading the record allows (docs/diagnose.md §M, "Unseen readings").
  // Closed-form fits: under large motion the credible set is the simulation's, and these are not.
  std::vector<ModelHeadline> unseen;
  if (!correct && !h.models.empty() && result.rejected_fits.size() == result.rejected.size()) {
    for (std::size_t i = 0; i < result.rejected.size(); ++i) {
      const CandidateTest& t = result.rejected[i];
      const ExtendedFit& f = result.rejected_fits[i];
      if (!std::isfinite(t.rss) || t.refused || is_data_defect(t.effect) || f.n != last.n) continue;
      if (evidence_bic(f) - h.models.front().evidence_bic >= kEquivalentBic) continue;
      std::vector<Effect> set = chosen;
      set.push_back(t.effect);
      std::sort(set.begin(), set.end());
      ModelHeadline m = model_headline(set, ExtendedModel(rocket, set), f, false);
      m.bic = f.bic;
      m.evidence_bic = evidence_bic(f);
      m.cover_reason = CoverReason::kUnseen;
      unseen.push_back(std::move(m));
    }
  }
  cover(h, unseen, /*undetermined=*/false);
  h.large_motion_nonlinear_fits = nonlinear_fits;
  h.large_motion_unresolved = static_cast<int>(unresolved.size());
  h.kappa = kappa;
  h.large_motion_chi2 = defect_chi2;
  h.large_motion_corrected = correct;
  h.selected_names = names_of(chosen, !result.outliers.empty());
  h.selected_bic = selected_bic;
  h.goal = headline_goal(h, options.goal);
  return h;
}

}  // namespace lever
