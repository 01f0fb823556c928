// Model extensions of the discrepancy workflow. The physics of each effect, and the
// derivation of the terms it adds to Eq. (1), are in docs/diagnose.md (§ numbers below).
#include "lever/model/effects.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <numeric>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "lever/errors.hpp"

namespace lever {

using Complex = std::complex<double>;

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

// The transverse forcing per unit principal-axis tilt of body 2 (docs/diagnose.md §6):
// f^ = (J2 - A2) Omega1^2 eps^ in rows A and B; returns the real 6-vectors for eps_y, eps_z.
std::pair<Vector6, Vector6> imbalance_forcing(const Rocket& rocket, double spin_rad_s) {
  const double c = (rocket.body2.transverse_inertia_kg_m2 - rocket.body2.axial_inertia_kg_m2) * spin_rad_s * spin_rad_s;
  Vector6 fy = Vector6::Zero(), fz = Vector6::Zero();
  fy(0) = fy(2) = c;
  fz(1) = fz(3) = c;
  return {fy, fz};
}
}  // namespace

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

void ExtendedModel::design(const Eigen::VectorXd& nl, std::span<const double> pitch_t_s,
                           std::span<const double> yaw_t_s, Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) const {
  const NonlinearValues v = unpack(nl);
  // One evaluation on the union of both channels' instants, then scattered.
  std::vector<double> t(pitch_t_s.begin(), pitch_t_s.end());
  t.insert(t.end(), yaw_t_s.begin(), yaw_t_s.end());
  // §9 then §8: the file's clock scaled to true time, then shifted to the true EOG.
  for (double& x : t) x = (1.0 + v.clock_scale) * x + v.eog_offset_ms * 1e-3;
  Eigen::MatrixXd gp, gy;
  if (time_varying_) {
    design_time_varying(v, t, gp, gy);
  } else {
    design_closed_form(v, t, gp, gy);
  }
  apply_instrument(v, gp, gy);
  const auto np = static_cast<Eigen::Index>(pitch_t_s.size());
  const auto ny = static_cast<Eigen::Index>(yaw_t_s.size());
  pitch.setZero(np, num_linear_);
  yaw.setZero(ny, num_linear_);
  // Columns: base 6, then bias (if any), launcher, imbalance, in theta's order.
  int col = 0;
  auto copy_state_col = [&](int state_col) {
    pitch.col(col) = gp.col(state_col).head(np);
    yaw.col(col) = gy.col(state_col).tail(ny);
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

void ExtendedModel::design_closed_form(const NonlinearValues& v, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                                       Eigen::MatrixXd& yaw) const {
  Rocket rocket = rocket_;
  rocket.stiffness_N_m_per_rad *= v.stiffness_factor;  // §3
  rocket.damping_N_m_s_per_rad *= v.damping_factor;    // §4
  const TwoBodyModel model(rocket);
  const std::vector<LinearInput> inputs = state_inputs(rocket, rocket.spin_rate_rad_s);
  pitch.resize(static_cast<Eigen::Index>(t_s.size()), static_cast<Eigen::Index>(inputs.size()));
  yaw.resizeLike(pitch);
  model.influence(inputs, t_s, pitch, yaw);
}

void ExtendedModel::design_time_varying(const NonlinearValues& v, std::span<const double> t_s,
                                        Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) const {
  Rocket rocket = rocket_;
  rocket.stiffness_N_m_per_rad *= v.stiffness_factor;
  rocket.damping_N_m_s_per_rad *= v.damping_factor;
  const double spin0 = rocket.spin_rate_rad_s;
  const double spin_accel = v.spin_accel_rad_s2;

  // B is a quadratic polynomial in Omega1 (docs/two-body-model.md §3), so three evaluations
  // give it exactly for any Omega1(t) = Omega1(0) + a t (§2 of docs/diagnose.md).
  Rocket r0 = rocket, r1 = rocket, rm = rocket;
  r0.spin_rate_rad_s = 0.0;
  r1.spin_rate_rad_s = 1.0;
  rm.spin_rate_rad_s = -1.0;
  const LinearMatrices m0 = linear_matrices(r0), m1 = linear_matrices(r1), mm = linear_matrices(rm);
  const Matrix6 I_inv = m0.I.inverse();
  const Matrix6 A0 = I_inv * m0.B, A1 = I_inv * (0.5 * (m1.B - mm.B)), A2 = I_inv * (0.5 * (m1.B + mm.B) - m0.B);
  // d Omega1/dt terms of the bent rocket's momentum (§2): row A -i a c3 h, row B -i a c4 h.
  const DerivedQuantities q = derive(rocket);
  const double J2 = rocket.body2.transverse_inertia_kg_m2, Ax2 = rocket.body2.axial_inertia_kg_m2;
  const double r2 = rocket.body2.r_m, L = rocket.body1.l_m + r2;
  const double c3 = J2 - Ax2 + q.sigma_kg * r2 * L, c4 = J2 - Ax2 + q.sigma_kg * r2 * r2;
  Matrix6 Bd = Matrix6::Zero();
  Bd(0, 5) = c3;
  Bd(1, 4) = -c3;
  Bd(2, 5) = c4;
  Bd(3, 4) = -c4;
  const Matrix6 Ad = I_inv * Bd;

  const std::vector<LinearInput> inputs = state_inputs(rocket, spin0);
  const auto n = static_cast<Eigen::Index>(inputs.size());
  // Y: 8 x n, rows x (6), Theta, Psi; one column per linear input.
  Eigen::MatrixXd Y0(8, n), F_const(6, n);
  Eigen::VectorXd imbalance_weight = Eigen::VectorXd::Zero(n);  // forcing scales with Omega1^2
  for (Eigen::Index c = 0; c < n; ++c) {
    const LinearInput& in = inputs[static_cast<std::size_t>(c)];
    Y0.block(0, c, 6, 1) = in.x0;
    Y0(6, c) = in.euler0.real();
    Y0(7, c) = in.euler0.imag();
    F_const.col(c) = I_inv * in.forcing;
  }
  if (has_imbalance_) {
    // The imbalance forcing was built at Omega1(0); rescale it by (Omega1(t)/Omega1(0))^2.
    imbalance_weight(n - 2) = imbalance_weight(n - 1) = 1.0;
  }
  const double K = v.aero_k;
  const Eigen::Matrix<double, 6, 2> I_inv_rowA = I_inv.leftCols<2>();

  auto rhs = [&](double t, const Eigen::MatrixXd& Y, Eigen::MatrixXd& dY) {
    const double spin = spin0 + spin_accel * t;
    const double phi = spin0 * t + 0.5 * spin_accel * t * t;
    const Matrix6 A = A0 + spin * A1 + spin * spin * A2 + spin_accel * Ad;
    const double c = std::cos(phi), s = std::sin(phi);
    dY.resize(8, n);
    dY.topRows<6>().noalias() = A * Y.topRows<6>();
    for (Eigen::Index k = 0; k < n; ++k) {
      double scale = 1.0;
      if (imbalance_weight(k) != 0.0) scale = (spin * spin) / (spin0 * spin0);
      dY.block(0, k, 6, 1) += scale * F_const.col(k);
    }
    if (K != 0.0) {
      // §7: aero moment on the rigid rocket, -K t^2 (Theta + i Psi) in ground axes, turned into
      // body-1 axes by e^{-i Phi}, acting in the rigid-body rows (row A).
      const double kt2 = -K * t * t;
      for (Eigen::Index k = 0; k < n; ++k) {
        const double ty = kt2 * Y(6, k), tz = kt2 * Y(7, k);  // ground-axes torque (Y, Z)
        const Eigen::Vector2d body(c * ty + s * tz, -s * ty + c * tz);
        dY.block(0, k, 6, 1) += I_inv_rowA * body;
      }
    }
    // Eq. (4) with Phi(t) = integral of Omega1.
    dY.row(6) = c * Y.row(0) - s * Y.row(1);
    dY.row(7) = s * Y.row(0) + c * Y.row(1);
  };

  auto nose_of = [&](double t, const Eigen::MatrixXd& Y, Eigen::Index row, Eigen::MatrixXd& P, Eigen::MatrixXd& Q) {
    const double phi = spin0 * t + 0.5 * spin_accel * t * t;
    const double c = std::cos(phi), s = std::sin(phi);
    P.row(row) = Y.row(6) + c * Y.row(4) - s * Y.row(5);  // Eq. (5a)
    Q.row(row) = Y.row(7) + s * Y.row(4) + c * Y.row(5);  // Eq. (5b)
  };

  const auto m = static_cast<Eigen::Index>(t_s.size());
  pitch.resize(m, n);
  yaw.resize(m, n);
  std::vector<std::size_t> order(t_s.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return t_s[a] < t_s[b]; });

  Eigen::MatrixXd k1, k2, k3, k4, tmp;
  auto advance = [&](Eigen::MatrixXd& Y, double& t, double t_target) {
    while (std::abs(t_target - t) > 1e-15) {
      const double remaining = t_target - t;
      const double steps = std::ceil(std::abs(remaining) / kTimeVaryingStep_s - 1e-9);
      const double h = remaining / std::max(1.0, steps);
      rhs(t, Y, k1);
      tmp = Y + 0.5 * h * k1;
      rhs(t + 0.5 * h, tmp, k2);
      tmp = Y + 0.5 * h * k2;
      rhs(t + 0.5 * h, tmp, k3);
      tmp = Y + h * k3;
      rhs(t + h, tmp, k4);
      Y += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      t = (steps <= 1.0) ? t_target : t + h;
    }
  };
  // Forward from EOG for t >= 0; backward from EOG for samples before it (a clock offset).
  Eigen::MatrixXd Y = Y0;
  double t = 0.0;
  for (std::size_t idx : order) {
    if (t_s[idx] < 0.0) continue;
    advance(Y, t, t_s[idx]);
    nose_of(t, Y, static_cast<Eigen::Index>(idx), pitch, yaw);
  }
  Y = Y0;
  t = 0.0;
  for (auto it = order.rbegin(); it != order.rend(); ++it) {
    if (t_s[*it] >= 0.0) continue;
    advance(Y, t, t_s[*it]);
    nose_of(t, Y, static_cast<Eigen::Index>(*it), pitch, yaw);
  }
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
