// The headline under model uncertainty (headline.hpp; docs/diagnose.md §M).
#include "lever/estimation/headline.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>

#include <Eigen/Dense>

#include "lever/errors.hpp"
#include "lever/estimation/detection.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/estimation/linearisation.hpp"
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
  if (const RateVector* vib = find_source(TransverseRate{h.total, h.sources}, "vibration")) {
    h.rate_mrad_s = vib->magnitude_mrad_s;
    h.rate_sigma_mrad_s = vib->sigma_mrad_s;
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
    const TwoBodyModel model(rocket);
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

/// One candidate of the credible set with its closed-form fit.
struct Candidate {
  std::vector<Effect> set;
  ExtendedModel model;
  ExtendedFit fit;
};

}  // namespace

GoalAssessment headline_goal(const Headline& headline, const GoalSpec& spec) {
  std::vector<stats::PlanarEstimate> totals;
  for (const ModelHeadline& m : headline.models)
    totals.push_back({m.total.total.rate_mrad_s, m.total.total.covariance, m.weight});
  return assess_goal(totals, spec);
}

Headline diagnose_headline(const Rocket& rocket, const DiagnoseResult& result, const DiagnoseOptions& options) {
  const bool incomplete = result.verdict == Verdict::kUnexplained;
  const ExtendedFit& last = result.final_step().fit;
  std::vector<Effect> chosen;
  for (const DiagnoseStep& s : result.steps)
    if (s.added && !is_data_defect(*s.added)) chosen.push_back(*s.added);
  std::sort(chosen.begin(), chosen.end());
  std::vector<Effect> pool = chosen;
  for (const DiagnoseStep& s : result.steps)
    for (const CandidateTest& c : s.candidates)
      if (c.significant && std::find(pool.begin(), pool.end(), c.effect) == pool.end()) pool.push_back(c.effect);
  std::sort(pool.begin(), pool.end());

  // The samples the final model used: every model is scored on the same data.
  const ExtendedFit* base_on_used = nullptr;
  for (const DiagnoseStep& s : result.steps)
    if (s.fit.effects.empty() && s.fit.n == last.n) base_on_used = &s.fit;
  const double kappa = incomplete ? residual_inflation(last) : 1.0;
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
  const bool correct = defect_chi2 > kLargeMotionChi2;
  double selected_bic = std::numeric_limits<double>::quiet_NaN();
  std::vector<ModelHeadline> models;
  for (const Candidate& c : candidates) {
    const std::vector<Effect>& set = c.set;
    const ExtendedModel& model = c.model;
    ExtendedFit fitted;
    const ExtendedFit* f = &c.fit;
    if (correct) {
      try {
        fitted = defect_corrected_fit(model, *f, result.samples_used);
        f = &fitted;
      } catch (const Error&) {
        continue;
      }
    }
    ModelHeadline m;
    if (set.empty() && !correct) {
      m = base_headline(rocket, result, incomplete);
    } else {
      m.effects = set;
      m.names = names_of(set, !result.outliers.empty());
      if (incomplete) {
        const Eigen::MatrixXd cov = coloured_covariance(model, result.samples_used, *f);
        m.total = transverse_rate_of(model, *f, &cov);
        m.coloured = true;
      } else {
        m.total = transverse_rate_of(model, *f);
      }
      const RateVector* vib = find_source(m.total, "vibration");
      m.vibration = vib ? *vib : RateVector{};
    }
    m.bic = f->bic;
    if (set == chosen) selected_bic = f->bic;
    // A coloured residual carries the evidence of fewer independent samples: n / kappa.
    const double n_eff = f->n / kappa;
    m.evidence_bic = incomplete ? n_eff * std::log(f->rss / f->n) + f->p * std::log(n_eff) : f->bic;
    models.push_back(std::move(m));
  }
  Headline h = average_headline(std::move(models), incomplete);
  h.kappa = kappa;
  h.large_motion_chi2 = defect_chi2;
  h.large_motion_corrected = correct;
  h.selected_names = names_of(chosen, !result.outliers.empty());
  h.selected_bic = selected_bic;
  h.goal = headline_goal(h, options.goal);
  return h;
}

}  // namespace lever
