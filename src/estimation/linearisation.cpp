// The closed form's error at large motion and the defect-corrected fit (linearisation.hpp;
// docs/diagnose.md §M, "Large motion").
#include "lever/estimation/linearisation.hpp"

#include "lever/model/nonlinear_sim.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

double LinearisationDefect::chi2(double noise_mrad) const {
  if (!(noise_mrad > 0.0)) return 0.0;
  double sum = 0.0;
  for (const std::vector<double>* v : {&pitch_mrad, &yaw_mrad})
    for (double x : *v) sum += x * x;
  return sum / (noise_mrad * noise_mrad);
}

LinearisationDefect linearisation_defect(const ExtendedModel& model, const Eigen::VectorXd& theta,
                                         const FitSamples& samples, double rel_tol) {
  Eigen::VectorXd physical = theta;
  for (int i = 0; i < model.num_params(); ++i) {
    const ExtendedParamInfo& info = model.params()[static_cast<std::size_t>(i)];
    if (info.effect >= 0 && effect_info(static_cast<Effect>(info.effect)).kind != EffectKind::kRocket)
      physical(i) = info.neutral;
  }
  Eigen::VectorXd closed_pitch, closed_yaw;
  model.predict(physical, samples.pitch.t_s, samples.yaw.t_s, closed_pitch, closed_yaw);

  // The rocket's effects switched on in the simulation by their catalog entries (the same
  // physics as lever-sim's hidden effects, sim/simulate.cpp), in fit units.
  Rocket rocket = model.rocket();
  NonlinearOptions o;
  for (Effect e : model.effects()) {
    const EffectInfo& entry = effect_info(e);
    if (entry.kind != EffectKind::kRocket) continue;
    std::vector<double> x;
    for (const EffectParam& p : entry.params) x.push_back(physical(model.index_of(p.name)));
    entry.nonlinear(x, rocket, o);
  }
  // 1e-8 relative (the default): the defect is wanted to ~1e-4 of the lever's noise (0.02 mrad
  // and up), not to the 1e-11 the simulation's conservation tests need.
  o.rel_tol = rel_tol;
  o.abs_tol = 1e-2 * rel_tol;
  const Params p = 1e-3 * physical.head<kNumParams>();  // mrad, mrad/s -> rad, rad/s

  LinearisationDefect d;
  // One integration when the channels share their instants (the usual lever), else one each.
  const std::vector<NonlinearSample> pitch = simulate_nonlinear(rocket, p, samples.pitch.t_s, o);
  const std::vector<NonlinearSample> yaw =
      samples.yaw.t_s == samples.pitch.t_s ? pitch : simulate_nonlinear(rocket, p, samples.yaw.t_s, o);
  d.pitch_mrad.reserve(pitch.size());
  d.yaw_mrad.reserve(yaw.size());
  for (std::size_t i = 0; i < pitch.size(); ++i)
    d.pitch_mrad.push_back(1e3 * pitch[i].pitch_rad - closed_pitch(static_cast<Eigen::Index>(i)));
  for (std::size_t i = 0; i < yaw.size(); ++i)
    d.yaw_mrad.push_back(1e3 * yaw[i].yaw_rad - closed_yaw(static_cast<Eigen::Index>(i)));
  return d;
}

ExtendedFit defect_corrected_fit(const ExtendedModel& model, const ExtendedFit& start, const FitSamples& samples,
                                 int rounds) {
  ExtendedFit f = start;
  for (int round = 0; round < rounds; ++round) {
    f = fit_extended(model, without_defect(samples, linearisation_defect(model, f.theta, samples)), f.theta);
  }
  return f;
}

FitSamples without_defect(const FitSamples& samples, const LinearisationDefect& d) {
  FitSamples out = samples;
  for (std::size_t i = 0; i < out.pitch.value_mrad.size(); ++i) out.pitch.value_mrad[i] -= d.pitch_mrad[i];
  for (std::size_t i = 0; i < out.yaw.value_mrad.size(); ++i) out.yaw.value_mrad[i] -= d.yaw_mrad[i];
  return out;
}

}  // namespace lever
