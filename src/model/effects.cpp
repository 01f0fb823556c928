// Model extensions of the discrepancy workflow: the effect catalog, the parameter layout and
// the closed-form design; the time-varying effects' integrators are in effects_integrators.cpp.
// The physics of each effect, and the derivation of the terms it adds to Eq. (1), are in
// docs/diagnose.md (§ numbers below).
#include "lever/model/effects.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <memory>
#include <mutex>
#include <numeric>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "effects_cache.hpp"
#include "lever/errors.hpp"

namespace lever {

using Complex = std::complex<double>;
using detail::imbalance_forcing;

const std::vector<EffectInfo>& effect_catalog() {
  static const std::vector<EffectInfo> catalog = {
      {Effect::kSensorBias, "sensor_bias", "constant offsets in pitch and yaw left after bias correction",
       {{"bias_pitch_mrad", "mrad", 0.0, 0.0, true}, {"bias_yaw_mrad", "mrad", 0.0, 0.0, true}}},
      {Effect::kSpinRateDrift, "spin_rate_drift", "spin rate changing linearly (spin torque T_A, Eq. 2)",
       {{"spin_accel_rad_s2", "rad/s^2", 0.0, 0.5, false}}},
      {Effect::kJointStiffness, "joint_stiffness", "joint stiffness differs from the rocket file's",
       {{"stiffness_factor", "1", 1.0, 1e-4, false}}},
      {Effect::kJointDamping, "joint_damping", "joint damping differs from the rocket file's",
       {{"damping_factor", "1", 1.0, 1e-3, false}}},
      {Effect::kLauncherRate, "launcher_rate", "extra rigid-body transverse rate at EOG (launcher motion)",
       {{"launcher_rate_y_mrad_s", "mrad/s", 0.0, 0.0, true},
        {"launcher_rate_z_mrad_s", "mrad/s", 0.0, 0.0, true}}},
      {Effect::kDynamicImbalance, "dynamic_imbalance", "forward body's principal axes tilted from its axis",
       {{"imbalance_y_mrad", "mrad", 0.0, 0.0, true}, {"imbalance_z_mrad", "mrad", 0.0, 0.0, true}}},
      {Effect::kAeroMoment, "aero_moment", "static aerodynamic moment growing as t^2 times angle of attack",
       {{"aero_k_N_m_per_rad_s2", "N m/(rad s^2)", 0.0, 10.0, false}}},
      {Effect::kEogTimeOffset, "eog_time_offset", "data clock offset from the true end-of-guidance",
       {{"eog_offset_ms", "ms", 0.0, 1e-3, false}}},
      {Effect::kClockScale, "clock_scale", "the lever's time base runs fast or slow: true time = (1 + e) x file time",
       {{"clock_scale", "1", 0.0, 1e-6, false}}},
      {Effect::kChannelGain, "channel_gain", "pitch and yaw scale factors differ: pitch x (1 + g), yaw x (1 - g)",
       {{"gain_difference", "1", 0.0, 1e-5, false}}},
      {Effect::kAxisSkew, "axis_skew", "the lever's pitch and yaw axes are not perpendicular (90 deg - skew)",
       {{"axis_skew_mrad", "mrad", 0.0, 1e-2, false}}},
      {Effect::kOutliers, "outliers", "isolated bad samples (a data defect): named and left out of the fit", {}},
  };
  return catalog;
}

const EffectInfo& effect_info(Effect effect) { return effect_catalog().at(static_cast<std::size_t>(effect)); }

std::optional<Effect> effect_from_name(std::string_view name) {
  for (const EffectInfo& info : effect_catalog())
    if (info.name == name) return info.effect;
  return std::nullopt;
}

namespace {
bool has(const std::vector<Effect>& effects, Effect e) {
  return std::find(effects.begin(), effects.end(), e) != effects.end();
}

// §6 / §M: the imbalanced body's momentum (A2 - J2) Omega1 (eps x e1) = i (J2 - A2) Omega1 eps^,
// fixed in the body, over I_T: (pitch, yaw) per unit (imbalance_y, imbalance_z).
Eigen::Matrix2d imbalance_momentum_rate_map(const Rocket& rocket) {
  const double c = (rocket.body2.transverse_inertia_kg_m2 - rocket.body2.axial_inertia_kg_m2) *
                   rocket.spin_rate_rad_s / derive(rocket).I_T_kg_m2;
  Eigen::Matrix2d M;
  M << 0.0, -c,  // i eps^ = -eps_z + i eps_y
      c, 0.0;
  return M;
}
}  // namespace

namespace detail {
// The transverse forcing per unit principal-axis tilt of body 2 (docs/diagnose.md §6):
// f^ = (J2 - A2) Omega1^2 eps^ in rows A and B; returns the real 6-vectors for eps_y, eps_z.
std::pair<Vector6, Vector6> imbalance_forcing(const Rocket& rocket, double spin_rad_s) {
  const double c = (rocket.body2.transverse_inertia_kg_m2 - rocket.body2.axial_inertia_kg_m2) * spin_rad_s * spin_rad_s;
  Vector6 fy = Vector6::Zero(), fz = Vector6::Zero();
  fy(0) = fy(2) = c;
  fz(1) = fz(3) = c;
  return {fy, fz};
}
}  // namespace detail

ExtendedModel::ExtendedModel(const Rocket& rocket, std::vector<Effect> effects) : rocket_(rocket) {
  std::sort(effects.begin(), effects.end());
  effects.erase(std::unique(effects.begin(), effects.end()), effects.end());
  effects_ = effects;
  has_bias_ = has(effects_, Effect::kSensorBias);
  has_launcher_ = has(effects_, Effect::kLauncherRate);
  has_imbalance_ = has(effects_, Effect::kDynamicImbalance);
  time_varying_ = has(effects_, Effect::kSpinRateDrift) || has(effects_, Effect::kAeroMoment);

  static const char* base_names[kNumParams] = {"theta_n0_mrad",        "psi_n0_mrad",  "theta_rate_n0_mrad_s",
                                               "psi_rate_n0_mrad_s", "alpha_y_mrad", "alpha_z_mrad"};
  static const char* base_units[kNumParams] = {"mrad", "mrad", "mrad/s", "mrad/s", "mrad", "mrad"};
  for (int j = 0; j < kNumParams; ++j) params_.push_back({base_names[j], base_units[j], -1, true, 0.0, 0.0});
  // Linear effects first (catalog order), then the nonlinear ones: theta = [linear | nonlinear].
  for (int pass = 0; pass < 2; ++pass) {
    for (Effect e : effects_) {
      for (const EffectParam& p : effect_info(e).params) {
        if (p.linear != (pass == 0)) continue;
        params_.push_back({p.name, p.unit, static_cast<int>(e), p.linear, p.neutral, p.fd_step});
      }
    }
  }
  num_linear_ = static_cast<int>(std::count_if(params_.begin(), params_.end(), [](const auto& p) { return p.linear; }));
  num_state_columns_ = kNumParams + (has_launcher_ ? 2 : 0) + (has_imbalance_ ? 2 : 0);
}

int ExtendedModel::index_of(std::string_view name) const {
  for (int i = 0; i < num_params(); ++i)
    if (params_[static_cast<std::size_t>(i)].name == name) return i;
  return -1;
}

Eigen::MatrixXd ExtendedModel::transverse_rate_map() const {
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(2, num_linear_);
  M.leftCols<kNumParams>() = eog_transverse_rate_map(rocket_);
  if (has_launcher_) {
    // §5: a rigid rotation of the whole rocket: H^ gains I_T dOmega (transverse_momentum_rate
    // of that state), the rate the launcher gave, one for one.
    const int y = index_of("launcher_rate_y_mrad_s");
    for (int c = 0; c < 2; ++c) {
      Vector6 x0 = Vector6::Zero();
      x0(c) = 1.0;
      M.col(y + c) = transverse_momentum_rate(rocket_, x0);
    }
  }
  if (has_imbalance_) M.middleCols<2>(index_of("imbalance_y_mrad")) = imbalance_momentum_rate_map(rocket_);
  return M;
}

Eigen::VectorXd ExtendedModel::neutral_theta(const Params& base_si) const {
  Eigen::VectorXd theta(num_params());
  for (int i = 0; i < num_params(); ++i) theta(i) = params_[static_cast<std::size_t>(i)].neutral;
  theta.head<kNumParams>() = base_si * 1e3;  // rad -> mrad, rad/s -> mrad/s
  return theta;
}

ExtendedModel::NonlinearValues ExtendedModel::unpack(const Eigen::VectorXd& nl) const {
  if (nl.size() != num_nonlinear()) throw ModelError("extended model: wrong number of nonlinear parameters");
  NonlinearValues v;
  for (int i = 0; i < num_nonlinear(); ++i) {
    const std::string& name = params_[static_cast<std::size_t>(num_linear_ + i)].name;
    const double x = nl(i);
    if (name == "spin_accel_rad_s2") v.spin_accel_rad_s2 = x;
    else if (name == "stiffness_factor") v.stiffness_factor = x;
    else if (name == "damping_factor") v.damping_factor = x;
    else if (name == "aero_k_N_m_per_rad_s2") v.aero_k = x;
    else if (name == "eog_offset_ms") v.eog_offset_ms = x;
    else if (name == "clock_scale") v.clock_scale = x;
    else if (name == "gain_difference") v.gain_diff = x;
    else if (name == "axis_skew_mrad") v.axis_skew_rad = x * 1e-3;
  }
  return v;
}

std::vector<LinearInput> ExtendedModel::state_inputs(const Rocket& rocket, double spin_rad_s) const {
  const TwoBodyModel base(rocket);
  std::vector<LinearInput> inputs;
  for (int j = 0; j < kNumParams; ++j) inputs.push_back(base.parameter_input(j));
  if (has_launcher_) {
    // §5: an extra rigid-body rate of the whole rocket at EOG adds to body 1's rate only
    // (the relative rate of body 2 is unchanged), so P and Q no longer move along the line.
    for (int c = 0; c < 2; ++c) {
      LinearInput in;
      in.x0(c) = 1.0;
      inputs.push_back(in);
    }
  }
  if (has_imbalance_) {
    const auto [fy, fz] = imbalance_forcing(rocket, spin_rad_s);
    LinearInput iy, iz;
    iy.forcing = fy;
    iz.forcing = fz;
    inputs.push_back(iy);
    inputs.push_back(iz);
  }
  return inputs;
}

namespace {

// The instants of both channels, each once (the two channels of a lever usually share their
// clock), and the row of each channel's sample in that list.
struct Instants {
  std::vector<double> t;
  std::vector<Eigen::Index> pitch_row, yaw_row;
};

Instants distinct_instants(std::span<const double> pitch_t_s, std::span<const double> yaw_t_s) {
  Instants in;
  in.pitch_row.resize(pitch_t_s.size());
  in.yaw_row.resize(yaw_t_s.size());
  if (std::equal(pitch_t_s.begin(), pitch_t_s.end(), yaw_t_s.begin(), yaw_t_s.end())) {
    in.t.assign(pitch_t_s.begin(), pitch_t_s.end());
    std::iota(in.pitch_row.begin(), in.pitch_row.end(), Eigen::Index{0});
    std::iota(in.yaw_row.begin(), in.yaw_row.end(), Eigen::Index{0});
    return in;
  }
  std::vector<double> all(pitch_t_s.begin(), pitch_t_s.end());
  all.insert(all.end(), yaw_t_s.begin(), yaw_t_s.end());
  std::vector<std::size_t> order(all.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return all[a] < all[b]; });
  for (std::size_t k : order) {
    if (in.t.empty() || in.t.back() != all[k]) in.t.push_back(all[k]);
    const auto row = static_cast<Eigen::Index>(in.t.size() - 1);
    if (k < pitch_t_s.size()) in.pitch_row[k] = row;
    else in.yaw_row[k - pitch_t_s.size()] = row;
  }
  return in;
}

}  // namespace

void ExtendedModel::design(const Eigen::VectorXd& nl, std::span<const double> pitch_t_s,
                           std::span<const double> yaw_t_s, Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) const {
  const NonlinearValues v = unpack(nl);
  // One evaluation on the distinct instants of both channels, then scattered: each instant's
  // response does not depend on the other instants evaluated with it.
  Instants in = distinct_instants(pitch_t_s, yaw_t_s);
  // §9 then §8: the file's clock scaled to true time, then shifted to the true EOG.
  for (double& x : in.t) x = (1.0 + v.clock_scale) * x + v.eog_offset_ms * 1e-3;
  Eigen::MatrixXd gp, gy;
  if (time_varying_) {
    design_time_varying(v, in.t, gp, gy);
  } else {
    design_closed_form(v, in.t, gp, gy);
  }
  apply_instrument(v, gp, gy);
  const auto np = static_cast<Eigen::Index>(pitch_t_s.size());
  const auto ny = static_cast<Eigen::Index>(yaw_t_s.size());
  pitch.setZero(np, num_linear_);
  yaw.setZero(ny, num_linear_);
  // Columns: base 6, then bias (if any), launcher, imbalance, in theta's order.
  int col = 0;
  auto copy_state_col = [&](int state_col) {
    for (Eigen::Index i = 0; i < np; ++i) pitch(i, col) = gp(in.pitch_row[static_cast<std::size_t>(i)], state_col);
    for (Eigen::Index i = 0; i < ny; ++i) yaw(i, col) = gy(in.yaw_row[static_cast<std::size_t>(i)], state_col);
    ++col;
  };
  for (int j = 0; j < kNumParams; ++j) copy_state_col(j);
  if (has_bias_) {
    pitch.col(col++).setOnes();  // §1: the offset adds to the pitch channel only
    yaw.col(col++).setOnes();
  }
  int state_col = kNumParams;
  if (has_launcher_) {
    copy_state_col(state_col++);
    copy_state_col(state_col++);
  }
  if (has_imbalance_) {
    copy_state_col(state_col++);
    copy_state_col(state_col++);
  }
}

void ExtendedModel::apply_instrument(const NonlinearValues& v, Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) const {
  if (v.gain_diff == 0.0 && v.axis_skew_rad == 0.0) return;
  // docs/diagnose.md §11: each channel reads the nose-angle vector along its own axis, the
  // pitch axis turned by +skew/2 toward yaw and the yaw axis by +skew/2 toward pitch:
  //   pitch_read = cos(skew/2) pitch + sin(skew/2) yaw
  //   yaw_read = sin(skew/2) pitch + cos(skew/2) yaw
  // §10: then each channel's amplifier:
  //   pitch_meas = (1 + g) pitch_read
  //   yaw_meas = (1 - g) yaw_read
  const double c = std::cos(0.5 * v.axis_skew_rad), s = std::sin(0.5 * v.axis_skew_rad);
  const Eigen::MatrixXd p = pitch;
  pitch = (1.0 + v.gain_diff) * (c * p + s * yaw);
  yaw = (1.0 - v.gain_diff) * (s * p + c * yaw);
}

std::shared_ptr<const ExtendedModel::ClosedForm> ExtendedModel::closed_form(const NonlinearValues& v) const {
  {
    const std::lock_guard<std::mutex> lock(taylor_cache_.impl->mutex);
    const auto& kept = taylor_cache_.impl->closed_form;
    if (kept && kept->stiffness_factor == v.stiffness_factor && kept->damping_factor == v.damping_factor) return kept;
  }
  Rocket rocket = rocket_;
  rocket.stiffness_N_m_per_rad *= v.stiffness_factor;  // §3
  rocket.damping_N_m_s_per_rad *= v.damping_factor;    // §4
  auto made = std::make_shared<const ClosedForm>(
      ClosedForm{v.stiffness_factor, v.damping_factor, TwoBodyModel(rocket), state_inputs(rocket, rocket.spin_rate_rad_s)});
  const std::lock_guard<std::mutex> lock(taylor_cache_.impl->mutex);
  taylor_cache_.impl->closed_form = made;
  return made;
}

void ExtendedModel::design_closed_form(const NonlinearValues& v, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                                       Eigen::MatrixXd& yaw) const {
  const std::shared_ptr<const ClosedForm> cf = closed_form(v);
  pitch.resize(static_cast<Eigen::Index>(t_s.size()), static_cast<Eigen::Index>(cf->inputs.size()));
  yaw.resizeLike(pitch);
  cf->model.influence(cf->inputs, t_s, pitch, yaw);
}

void ExtendedModel::predict(const Eigen::VectorXd& theta, std::span<const double> pitch_t_s,
                            std::span<const double> yaw_t_s, Eigen::VectorXd& pitch_mrad,
                            Eigen::VectorXd& yaw_mrad) const {
  Eigen::MatrixXd gp, gy;
  design(theta.tail(num_nonlinear()), pitch_t_s, yaw_t_s, gp, gy);
  // G maps milli-units of SI inputs to milliradians one to one.
  pitch_mrad = gp * theta.head(num_linear_);
  yaw_mrad = gy * theta.head(num_linear_);
}

}  // namespace lever
