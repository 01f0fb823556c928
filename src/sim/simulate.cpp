#include "lever/sim/simulate.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <span>
#include <vector>

#include <fmt/format.h>

#include "lever/model/effects.hpp"
#include "lever/errors.hpp"
#include "lever/io/beam_file.hpp"
#include "lever/model/modal_model.hpp"
#include "lever/model/nonlinear_sim.hpp"

namespace lever {

bool HiddenEffects::any() const {
  return sensor_bias_mrad.squaredNorm() > 0 || spin_accel_rad_s2 != 0 || stiffness_factor != 1 ||
         damping_factor != 1 || launcher_rate_mrad_s.squaredNorm() > 0 || imbalance_rad != 0 || aero_k != 0 ||
         eog_offset_ms != 0;
}

bool HiddenEffects::instrument() const {
  return clock_scale != 0 || channel_gain != Eigen::Vector2d::Ones() || axis_skew_mrad != 0 ||
         (outlier_count > 0 && outlier_mrad != 0) || catalog.any();
}

void CatalogInstrument::set(std::string_view param, double value) {
  const CatalogParam p = catalog_param(param);
  if (p.entry->role != ModelRole::kTimeMap && p.entry->role != ModelRole::kReading)
    throw ModelError(fmt::format("'{}' is not a parameter of an instrument time map or reading", param));
  // These have their own fields (the gains as the two channels' absolute scale factors).
  for (Effect typed : {Effect::kEogTimeOffset, Effect::kClockScale, Effect::kAxisSkew, Effect::kChannelGain})
    if (p.entry->effect == typed)
      throw ModelError(fmt::format("the hidden {} is set by its own field, not by name", p.entry->name));
  if (!std::isfinite(value)) throw ModelError(fmt::format("the hidden {} must be finite (got {})", param, value));
  auto it = std::find_if(settings.begin(), settings.end(), [&](const Setting& s) { return s.entry == p.entry; });
  if (it == settings.end()) {
    Setting s{p.entry, {}};
    for (const EffectParam& q : p.entry->params) s.values.push_back(q.neutral);
    settings.push_back(s);
    it = settings.end() - 1;
  }
  it->values[p.index] = value;
}

bool CatalogInstrument::any() const {
  for (const Setting& s : settings)
    for (std::size_t i = 0; i < s.values.size(); ++i)
      if (s.values[i] != s.entry->params[i].neutral) return true;
  return false;
}

namespace {

// The instrument's time maps and readings (docs/diagnose.md §8-§11), each with its entry's
// values, in the order of their stages on the signal path: the catalog's by name, and the
// typed clock, EOG offset and skew through the same entries.
std::vector<CatalogInstrument::Setting> instrument_steps(const HiddenEffects& h, ModelRole role) {
  std::vector<CatalogInstrument::Setting> steps;
  auto typed = [&](Effect e, double value) {
    if (value != 0.0 && effect_info(e).role == role) steps.push_back({&effect_info(e), {value}});
  };
  typed(Effect::kEogTimeOffset, h.eog_offset_ms);
  typed(Effect::kClockScale, h.clock_scale);
  typed(Effect::kAxisSkew, h.axis_skew_mrad);
  for (const CatalogInstrument::Setting& s : h.catalog.settings)
    if (s.entry->role == role) steps.push_back(s);
  std::stable_sort(steps.begin(), steps.end(), [](const auto& a, const auto& b) { return a.entry->stage < b.entry->stage; });
  return steps;
}

// §12: isolated bad samples, chosen by their own random stream so that the noise of a
// record with outliers is the noise of the same record without them. Never two neighbours.
void add_outliers(const HiddenEffects& h, std::uint64_t seed, LeverRecord& record) {
  const std::size_t n = record.pitch.value_mrad.size();
  if (h.outlier_count <= 0 || h.outlier_mrad == 0.0 || n < 3) return;
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ULL);
  std::uniform_int_distribution<std::size_t> where(1, n - 2);
  std::bernoulli_distribution coin(0.5);
  std::vector<char> used(n, 0);
  for (int k = 0, tries = 0; k < h.outlier_count && tries < 1000; ++tries) {
    const std::size_t i = where(rng);
    if (used[i - 1] || used[i] || used[i + 1]) continue;
    used[i] = 1;
    Channel& ch = coin(rng) ? record.pitch : record.yaw;
    ch.value_mrad[i] += coin(rng) ? h.outlier_mrad : -h.outlier_mrad;
    ++k;
  }
}

/// The request's numbers, checked before anything is computed (ModelError names the quantity).
/// Returns the number of file instants.
double checked_count(const SimRequest& request) {
  if (!(request.dt_ms > 0.0) || !std::isfinite(request.dt_ms))
    throw ModelError(fmt::format("the sample interval must be positive (got {} ms)", request.dt_ms));
  if (!(request.t_end_ms >= 0.0) || !std::isfinite(request.t_end_ms))
    throw ModelError(fmt::format("the record must not end before EOG (end {} ms after EOG)", request.t_end_ms));
  if (!(request.noise_mrad >= 0.0) || !std::isfinite(request.noise_mrad))
    throw ModelError(fmt::format("the noise sigma must be >= 0 (got {} mrad)", request.noise_mrad));
  if (!(request.hidden.stiffness_factor > 0.0) || !std::isfinite(request.hidden.stiffness_factor))
    throw ModelError(fmt::format("the hidden joint stiffness factor must be positive (got {})", request.hidden.stiffness_factor));
  if (!(request.hidden.damping_factor >= 0.0) || !std::isfinite(request.hidden.damping_factor))
    throw ModelError(fmt::format("the hidden joint damping factor must be >= 0 (got {})", request.hidden.damping_factor));
  if (!(request.hidden.clock_scale > -0.5 && request.hidden.clock_scale < 0.5))
    throw ModelError(fmt::format("the hidden clock scale error must be between -0.5 and 0.5 (got {})", request.hidden.clock_scale));
  if (!request.hidden.channel_gain.allFinite() || !(request.hidden.channel_gain.minCoeff() > 0.0))
    throw ModelError("the hidden channel gains must both be positive");
  if (!std::isfinite(request.hidden.axis_skew_mrad) || std::abs(request.hidden.axis_skew_mrad) >= 1000.0)
    throw ModelError(fmt::format("the hidden axis skew must be below 1000 mrad in size (got {} mrad)", request.hidden.axis_skew_mrad));
  if (request.hidden.outlier_count < 0 || !std::isfinite(request.hidden.outlier_mrad))
    throw ModelError("the hidden outliers need a count >= 0 and a finite size");

  const double count = std::floor(request.t_end_ms / request.dt_ms + 1e-9) + 1.0;
  if (count > 1e7) throw ModelError(fmt::format("{:.0f} samples requested: at most 10 million", count));
  return count;
}

/// The hidden effects on the extended linear model (docs/diagnose.md), the rocket already
/// carrying the stiffness and damping factors, so only the other effects are added.
std::vector<NoseAngles> closed_form_with_effects(const Rocket& rocket, const SimRequest& request,
                                                 const std::vector<double>& t_s) {
  const HiddenEffects& hidden = request.hidden;
  std::vector<NoseAngles> nose(t_s.size());
  // The extended linear model with the rocket already changed, so only the other effects.
  std::vector<Effect> effects = {Effect::kLauncherRate, Effect::kDynamicImbalance};
  if (hidden.spin_accel_rad_s2 != 0.0) effects.push_back(Effect::kSpinRateDrift);
  if (hidden.aero_k != 0.0) effects.push_back(Effect::kAeroMoment);
  const ExtendedModel model(rocket, effects);
  Eigen::VectorXd theta = model.neutral_theta(request.truth);
  // index_of throws for a name no catalog effect has; -1: the effect is not simulated here.
  auto set = [&](const char* name, double v) {
    if (const int i = model.index_of(name); i >= 0) theta(i) = v;
  };
  set("launcher_rate_y_mrad_s", hidden.launcher_rate_mrad_s.x());
  set("launcher_rate_z_mrad_s", hidden.launcher_rate_mrad_s.y());
  set("imbalance_y_mrad", 1e3 * hidden.imbalance_rad * std::cos(hidden.imbalance_phase_rad));
  set("imbalance_z_mrad", 1e3 * hidden.imbalance_rad * std::sin(hidden.imbalance_phase_rad));
  set("spin_accel_rad_s2", hidden.spin_accel_rad_s2);
  set("aero_k_N_m_per_rad_s2", hidden.aero_k);
  Eigen::VectorXd pitch, yaw;
  model.predict(theta, t_s, t_s, pitch, yaw);
  for (std::size_t i = 0; i < t_s.size(); ++i)
    nose[i] = {pitch(static_cast<Eigen::Index>(i)) * 1e-3, yaw(static_cast<Eigen::Index>(i)) * 1e-3};
  return nose;
}

/// The slender-beam model from the launcher through EOG (docs/modal-model.md).
std::vector<NoseAngles> modal_history(const SimRequest& request, const std::vector<double>& t_s) {
  const HiddenEffects& hidden = request.hidden;
  std::vector<NoseAngles> nose(t_s.size());
  if (hidden.any()) throw ModelError("hidden effects are simulated by the nonlinear or the closed-form model, not the modal one");
  if (request.truth.head<4>().cwiseAbs().maxCoeff() != 0.0)
    throw ModelError("the modal model computes the EOG nose angles and rates from the guidance phase: give "
                     "the guidance time and the mode-1 amplitude instead of EOG angles and rates");
  const Beam beam = request.beam_file.empty() ? equivalent_beam(request.rocket) : load_beam_file(request.beam_file);
  const ModalModel model(beam, request.rocket);
  ModalInputs in;
  in.guidance_s = request.guidance_ms * 1e-3;
  in.mode1_amplitude_m = request.mode1_amplitude_mm * 1e-3;
  in.alpha_y_rad = request.truth(kAlphaY);
  in.alpha_z_rad = request.truth(kAlphaZ);
  const ModalRun run = model.simulate(in, t_s);
  for (std::size_t i = 0; i < t_s.size(); ++i) nose[i] = {run.samples[i].pitch_rad, run.samples[i].yaw_rad};
  return nose;
}

/// The hidden physical effects as the nonlinear simulation's options.
NonlinearOptions nonlinear_options(const Rocket& rocket, const HiddenEffects& hidden) {
  NonlinearOptions options;
  options.spin_torque_N_m = derive(rocket).I_A_kg_m2 * hidden.spin_accel_rad_s2;  // Eq. (2)
  options.launcher_rate_rad_s = hidden.launcher_rate_mrad_s * 1e-3;
  options.imbalance_rad = hidden.imbalance_rad *
                          Eigen::Vector2d(std::cos(hidden.imbalance_phase_rad), std::sin(hidden.imbalance_phase_rad));
  options.aero_k_N_m_per_rad_s2 = hidden.aero_k;
  return options;
}

/// The rocket the truth is simulated with: the file's, with the hidden joint factors.
Rocket true_rocket(const SimRequest& request) {
  Rocket rocket = request.rocket;
  rocket.stiffness_N_m_per_rad *= request.hidden.stiffness_factor;
  rocket.damping_N_m_s_per_rad *= request.hidden.damping_factor;
  return rocket;
}

/// Two rigid bodies, nonlinear (docs/nonlinear-sim.md), with the hidden physical effects.
std::vector<NoseAngles> nonlinear_history(const Rocket& rocket, const SimRequest& request,
                                          const std::vector<double>& t_s) {
  std::vector<NoseAngles> nose(t_s.size());
  const auto samples = simulate_nonlinear(rocket, request.truth, t_s, nonlinear_options(rocket, request.hidden));
  for (std::size_t i = 0; i < t_s.size(); ++i) nose[i] = {samples[i].pitch_rad, samples[i].yaw_rad};
  return nose;
}

/// The true nose angles at the model times t_s, by the requested model.
std::vector<NoseAngles> nose_history(const Rocket& rocket, const SimRequest& request, const std::vector<double>& t_s) {
  if (request.model == SimModel::kModal) return modal_history(request, t_s);
  if (request.model != SimModel::kClosedForm) return nonlinear_history(rocket, request, t_s);
  if (request.hidden.any()) return closed_form_with_effects(rocket, request, t_s);
  std::vector<NoseAngles> nose(t_s.size());
  const TwoBodyModel model(rocket);
  for (std::size_t i = 0; i < t_s.size(); ++i) nose[i] = model.nose_angles(request.truth, t_s[i]);
  return nose;
}

/// One channel's samples: the file's time tags, and their true times since EOG.
struct ChannelTimes {
  std::vector<double> time_ms, t_s;
};

/// What the lever writes: the nose angles at each channel's true instants, read by the
/// instrument's readings, scaled by each channel's gain, with its noise and bias, outliers.
LeverRecord lever_record(const Rocket& rocket, const SimRequest& request, const ChannelTimes& pitch_times,
                         const ChannelTimes& yaw_times) {
  const HiddenEffects& hidden = request.hidden;
  LeverRecord record;
  record.source = "lever-sim";
  record.flight = request.flight;
  record.rocket_ref = request.rocket_ref;
  record.t_eog_ms = 0.0;
  std::string model_name = request.model == SimModel::kClosedForm ? "closed-form" : "nonlinear";
  if (request.model == SimModel::kModal)
    model_name = fmt::format("modal model, guidance {} ms, mode-1 amplitude {} mm, beam {}", request.guidance_ms,
                             request.mode1_amplitude_mm, request.beam_file.empty() ? "equivalent" : request.beam_file);
  record.metadata = {{"flight", record.flight},
                     {"rocket", record.rocket_ref},
                     {"t_eog_ms", "0.0"},
                     {"note", fmt::format("bias-corrected; simulated by lever-sim ({} model, noise {} mrad, seed {})",
                                          model_name, request.noise_mrad, request.seed)}};
  // The nose angles once per distinct true instant of the two channels.
  const bool shared = pitch_times.t_s == yaw_times.t_s;
  std::vector<double> instants = pitch_times.t_s;
  if (!shared) {
    instants.insert(instants.end(), yaw_times.t_s.begin(), yaw_times.t_s.end());
    std::sort(instants.begin(), instants.end());
    instants.erase(std::unique(instants.begin(), instants.end()), instants.end());
  }
  const std::vector<NoseAngles> nose = nose_history(rocket, request, instants);
  const auto n = static_cast<Eigen::Index>(instants.size());
  Eigen::MatrixXd pitch(n, 1), yaw(n, 1);
  for (Eigen::Index i = 0; i < n; ++i) {
    pitch(i, 0) = nose[static_cast<std::size_t>(i)].pitch_rad;
    yaw(i, 0) = nose[static_cast<std::size_t>(i)].yaw_rad;
  }
  for (const CatalogInstrument::Setting& step : instrument_steps(hidden, ModelRole::kReading))
    step.entry->read(step.values, pitch, yaw);
  auto row = [&](const std::vector<double>& t_s, std::size_t i) {
    if (shared) return static_cast<Eigen::Index>(i);
    return static_cast<Eigen::Index>(std::lower_bound(instants.begin(), instants.end(), t_s[i]) - instants.begin());
  };

  std::mt19937_64 rng(request.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const std::size_t np = pitch_times.t_s.size(), ny = yaw_times.t_s.size();
  for (std::size_t i = 0; i < std::max(np, ny); ++i) {
    // One draw per channel and file instant, pitch first (the same noise whatever the effects).
    if (i < np) {
      const double pitch_noise = request.noise_mrad * gauss(rng);
      record.pitch.time_ms.push_back(pitch_times.time_ms[i]);
      record.pitch.value_mrad.push_back(hidden.channel_gain.x() * pitch(row(pitch_times.t_s, i), 0) * 1e3 +
                                        pitch_noise + hidden.sensor_bias_mrad.x());
      record.pitch.line.push_back(0);
    }
    if (i < ny) {
      const double yaw_noise = request.noise_mrad * gauss(rng);
      record.yaw.time_ms.push_back(yaw_times.time_ms[i]);
      record.yaw.value_mrad.push_back(hidden.channel_gain.y() * yaw(row(yaw_times.t_s, i), 0) * 1e3 + yaw_noise +
                                      hidden.sensor_bias_mrad.y());
      record.yaw.line.push_back(0);
    }
  }
  add_outliers(hidden, request.seed, record);
  return record;
}

}  // namespace

LeverRecord simulate_flight(const SimRequest& request) {
  const double count = checked_count(request);
  // File times, and each channel's true time since EOG by the instrument's time maps (§8-§9 of
  // docs/diagnose.md, on the file's clock in ms): samples that would fall before the true EOG
  // are not written.
  const std::vector<CatalogInstrument::Setting> maps = instrument_steps(request.hidden, ModelRole::kTimeMap);
  auto channel = [&](LeverChannel which) {
    std::vector<double> file_ms, tau_ms;
    for (int i = 0; i < static_cast<int>(count); ++i) file_ms.push_back(i * request.dt_ms);
    tau_ms = file_ms;
    for (const CatalogInstrument::Setting& step : maps) step.entry->time_map(step.values, which, tau_ms, 1.0);
    ChannelTimes out;
    for (std::size_t i = 0; i < file_ms.size(); ++i) {
      if (tau_ms[i] < 0.0) continue;
      out.time_ms.push_back(file_ms[i]);
      out.t_s.push_back(tau_ms[i] * 1e-3);
    }
    return out;
  };
  return lever_record(true_rocket(request), request, channel(LeverChannel::kPitch), channel(LeverChannel::kYaw));
}

Eigen::Vector2d true_transverse_rate_mrad_s(const SimRequest& request) {
  checked_count(request);
  if (request.model == SimModel::kModal)
    throw ModelError("the transverse angular momentum at EOG is measured in the nonlinear two-body simulation");
  const Rocket rocket = true_rocket(request);
  const double t0 = 0.0;
  const NonlinearSample s =
      simulate_nonlinear(rocket, request.truth, std::span<const double>(&t0, 1), nonlinear_options(rocket, request.hidden))
          .front();
  return transverse_rate_mrad_s(s, derive(request.rocket).I_T_kg_m2);
}

}  // namespace lever
