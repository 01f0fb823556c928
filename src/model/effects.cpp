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
  num_state_columns_ = kNumParams;
  for (Effect e : effects_) {
    const EffectInfo& info = effect_info(e);
    time_varying_ = time_varying_ || info.time_varying;
    if (info.role == ModelRole::kStateColumns) num_state_columns_ += static_cast<int>(info.params.size());
  }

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
}

int ExtendedModel::index_of(std::string_view name) const {
  for (int i = 0; i < num_params(); ++i)
    if (params_[static_cast<std::size_t>(i)].name == name) return i;
  (void)catalog_param(name);  // a name no effect has is an error, not an absent parameter
  return -1;
}

Eigen::MatrixXd ExtendedModel::transverse_rate_map() const {
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(2, num_linear_);
  M.leftCols<kNumParams>() = eog_transverse_rate_map(rocket_);
  for (Effect e : effects_) {
    const EffectInfo& info = effect_info(e);
    if (info.momentum == nullptr) continue;
    M.middleCols(index_of(info.params.front().name), static_cast<Eigen::Index>(info.params.size())) =
        info.momentum(rocket_);
  }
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
  Eigen::Index k = 0;  // the nonlinear block holds each effect's parameters, in catalog order
  for (Effect e : effects_) {
    const EffectInfo& info = effect_info(e);
    if (info.role != ModelRole::kDynamics && info.role != ModelRole::kTimeMap && info.role != ModelRole::kReading)
      continue;
    std::vector<double> x;
    for (std::size_t j = 0; j < info.params.size(); ++j) x.push_back(nl(k++));
    if (info.role == ModelRole::kDynamics) info.set_dynamics(x, v.dyn);
    else (info.role == ModelRole::kTimeMap ? v.time_maps : v.readings).push_back({&info, std::move(x)});
  }
  for (std::vector<Step>* steps : {&v.time_maps, &v.readings})
    std::stable_sort(steps->begin(), steps->end(), [](const Step& a, const Step& b) { return a.entry->stage < b.entry->stage; });
  return v;
}

std::vector<LinearInput> ExtendedModel::state_inputs(const TwoBodyModel& base, double spin_rad_s) const {
  const Rocket& rocket = base.rocket();
  std::vector<LinearInput> inputs;
  for (int j = 0; j < kNumParams; ++j) inputs.push_back(base.parameter_input(j));
  for (Effect e : effects_) {
    const EffectInfo& info = effect_info(e);
    if (info.role != ModelRole::kStateColumns) continue;
    for (LinearInput& in : info.state_inputs(rocket, spin_rad_s)) inputs.push_back(in);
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
  // Each channel's file times mapped to true times since EOG by the instrument's time maps
  // (§8, §9), then one evaluation on the distinct instants of both channels, scattered: each
  // instant's response does not depend on the other instants evaluated with it.
  std::vector<double> tp(pitch_t_s.begin(), pitch_t_s.end()), ty(yaw_t_s.begin(), yaw_t_s.end());
  for (const Step& s : v.time_maps) {
    s.entry->time_map(s.values, LeverChannel::kPitch, tp, 1e-3);
    s.entry->time_map(s.values, LeverChannel::kYaw, ty, 1e-3);
  }
  const Instants in = distinct_instants(tp, ty);
  Eigen::MatrixXd gp, gy;
  if (time_varying_) {
    design_time_varying(v, in.t, gp, gy);
  } else {
    design_closed_form(v, in.t, gp, gy);
  }
  // §10-§11: the lever's channels as linear maps of the true nose angles at each instant.
  for (const Step& s : v.readings) s.entry->read(s.values, gp, gy);
  const auto np = static_cast<Eigen::Index>(pitch_t_s.size());
  const auto ny = static_cast<Eigen::Index>(yaw_t_s.size());
  pitch.setZero(np, num_linear_);
  yaw.setZero(ny, num_linear_);
  // Columns in theta's order: base 6, then each linear effect's, in catalog order.
  int col = 0;
  auto copy_state_col = [&](int state_col) {
    for (Eigen::Index i = 0; i < np; ++i) pitch(i, col) = gp(in.pitch_row[static_cast<std::size_t>(i)], state_col);
    for (Eigen::Index i = 0; i < ny; ++i) yaw(i, col) = gy(in.yaw_row[static_cast<std::size_t>(i)], state_col);
    ++col;
  };
  for (int j = 0; j < kNumParams; ++j) copy_state_col(j);
  int state_col = kNumParams;
  for (Effect e : effects_) {
    const EffectInfo& info = effect_info(e);
    const auto q = static_cast<int>(info.params.size());
    if (info.role == ModelRole::kOffsetColumns) {
      // §1: parameter k is an offset of channel k only (pitch, yaw).
      for (int k = 0; k < q; ++k) (k == 0 ? pitch : yaw).col(col++).setOnes();
    } else if (info.role == ModelRole::kStateColumns) {
      for (int k = 0; k < q; ++k) copy_state_col(state_col++);
    }
  }
}

std::shared_ptr<const TwoBodyModel> ExtendedModel::joint_model(const NonlinearValues& v) const {
  if (v.dyn.stiffness_factor == 1.0 && v.dyn.damping_factor == 1.0) return shared_two_body_model(rocket_);
  Rocket rocket = rocket_;
  rocket.stiffness_N_m_per_rad *= v.dyn.stiffness_factor;  // §3
  rocket.damping_N_m_s_per_rad *= v.dyn.damping_factor;    // §4
  return std::make_shared<const TwoBodyModel>(rocket);
}

std::shared_ptr<const ExtendedModel::ClosedForm> ExtendedModel::closed_form(const NonlinearValues& v) const {
  {
    const std::lock_guard<std::mutex> lock(taylor_cache_.impl->mutex);
    const auto& kept = taylor_cache_.impl->closed_form;
    if (kept && kept->stiffness_factor == v.dyn.stiffness_factor && kept->damping_factor == v.dyn.damping_factor)
      return kept;
  }
  const std::shared_ptr<const TwoBodyModel> model = joint_model(v);
  auto made = std::make_shared<const ClosedForm>(
      ClosedForm{v.dyn.stiffness_factor, v.dyn.damping_factor, model, state_inputs(*model, model->rocket().spin_rate_rad_s)});
  const std::lock_guard<std::mutex> lock(taylor_cache_.impl->mutex);
  taylor_cache_.impl->closed_form = made;
  return made;
}

void ExtendedModel::design_closed_form(const NonlinearValues& v, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                                       Eigen::MatrixXd& yaw) const {
  const std::shared_ptr<const ClosedForm> cf = closed_form(v);
  pitch.resize(static_cast<Eigen::Index>(t_s.size()), static_cast<Eigen::Index>(cf->inputs.size()));
  yaw.resizeLike(pitch);
  cf->model->influence(cf->inputs, t_s, pitch, yaw);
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
