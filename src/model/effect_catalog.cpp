// The effect catalog: one entry per effect, everything the model, the workflow, the simulation
// and the report need to know about it (effects.hpp; the fields in docs/diagnose.md "Adding an
// effect", the physics of each in the § given at its entry).
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include <fmt/format.h>

#include "effects_cache.hpp"
#include "lever/errors.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/nonlinear_sim.hpp"

namespace lever {

namespace effects {
// The physics of effects in a file of their own (src/model/effects/).
void channel_delay_time_map(std::span<const double> x, LeverChannel channel, std::span<double> t, double ms);
}  // namespace effects

namespace {

std::vector<double> linear_grid(double step, int half_count) {
  std::vector<double> g;
  for (int i = -half_count; i <= half_count; ++i) g.push_back(step * i);
  return g;
}

// The EOG offset's locating grid: 0.25 ms steps within the range (15 ms), a sixth of the ~1.5 ms
// spacing of the offset's aliases on these rockets (docs/diagnose.md §G "Two basins"), then
// 0.5 ms steps to 45 ms, three times the range. An offset beyond the range is then fitted where
// it is, refused and its reading covered (docs/diagnose.md "Physical ranges"), rather than
// aliased into the range and explained with two more effects. 1 ms steps beyond 10 ms left a
// GEM 7 record cut 38.5 ms after EOG aliased into the range (z = +93).
std::vector<double> eog_offset_grid() {
  std::vector<double> g = linear_grid(0.25, 60);
  for (int i = 31; i <= 90; ++i) {
    g.insert(g.begin(), -0.5 * i);
    g.push_back(0.5 * i);
  }
  return g;
}

std::vector<double> log_grid(double lo, double hi, int n) {
  std::vector<double> g;
  for (int i = 0; i < n; ++i) g.push_back(lo * std::pow(hi / lo, i / double(n - 1)));
  return g;
}

// §5: the launcher's extra rigid-body rate adds to body 1's rate only at EOG (the relative rate
// of body 2 is unchanged), so P and Q no longer move along the line.
std::vector<LinearInput> launcher_inputs(const Rocket&, double) {
  std::vector<LinearInput> inputs;
  for (int c = 0; c < 2; ++c) {
    LinearInput in;
    in.x0(c) = 1.0;
    inputs.push_back(in);
  }
  return inputs;
}

// §5 / §M: a rigid rotation of the whole rocket: H^ gains I_T dOmega, the rate the launcher
// gave, one for one.
Eigen::MatrixXd launcher_momentum(const Rocket& rocket) {
  Eigen::MatrixXd M(2, 2);
  for (int c = 0; c < 2; ++c) {
    Vector6 x0 = Vector6::Zero();
    x0(c) = 1.0;
    M.col(c) = transverse_momentum_rate(rocket, x0);
  }
  return M;
}

// §6: the imbalanced body's transverse forcing per unit tilt, rows A and B.
std::vector<LinearInput> imbalance_inputs(const Rocket& rocket, double spin_rad_s) {
  const auto [fy, fz] = detail::imbalance_forcing(rocket, spin_rad_s);
  LinearInput iy, iz;
  iy.forcing = fy;
  iz.forcing = fz;
  return {iy, iz};
}

// §6 / §M: the imbalanced body's momentum (A2 - J2) Omega1 (eps x e1) = i (J2 - A2) Omega1 eps^,
// fixed in the body, over I_T: (pitch, yaw) per unit (imbalance_y, imbalance_z).
Eigen::MatrixXd imbalance_momentum(const Rocket& rocket) {
  const double c = (rocket.body2.transverse_inertia_kg_m2 - rocket.body2.axial_inertia_kg_m2) *
                   rocket.spin_rate_rad_s / derive(rocket).I_T_kg_m2;
  Eigen::MatrixXd M(2, 2);
  M << 0.0, -c,  // i eps^ = -eps_z + i eps_y
      c, 0.0;
  return M;
}

// §11: each channel reads the nose-angle vector along its own axis, the pitch axis turned by
// +skew/2 toward yaw and the yaw axis by +skew/2 toward pitch:
//   pitch_read = cos(skew/2) pitch + sin(skew/2) yaw
//   yaw_read = sin(skew/2) pitch + cos(skew/2) yaw
void read_skewed(std::span<const double> x, Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) {
  const double skew_rad = x[0] * 1e-3;
  const double c = std::cos(0.5 * skew_rad), s = std::sin(0.5 * skew_rad);
  const Eigen::MatrixXd p = pitch;
  pitch = c * p + s * yaw;
  yaw = s * p + c * yaw;
}

// §10: each channel's amplifier:
//   pitch_meas = (1 + g) pitch_read
//   yaw_meas = (1 - g) yaw_read
void read_gains(std::span<const double> x, Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) {
  pitch = (1.0 + x[0]) * pitch;
  yaw = (1.0 - x[0]) * yaw;
}

// §9: the file's clock scaled to true time.
void clock_time_map(std::span<const double> x, LeverChannel, std::span<double> t, double) {
  for (double& v : t) v = (1.0 + x[0]) * v;
}

// §8: the file's t = 0 shifted to the true EOG.
void eog_time_map(std::span<const double> x, LeverChannel, std::span<double> t, double ms) {
  for (double& v : t) v = v + x[0] * ms;
}

EffectInfo entry(Effect effect, std::string name, std::string summary, EffectKind kind, ModelRole role,
                 std::string momentum_source) {
  EffectInfo e;
  e.effect = effect;
  e.name = std::move(name);
  e.summary = std::move(summary);
  e.kind = kind;
  e.role = role;
  e.momentum_source = std::move(momentum_source);
  return e;
}

std::vector<EffectInfo> make_catalog() {
  std::vector<EffectInfo> c;
  {
    EffectInfo e = entry(Effect::kSensorBias, "sensor_bias", "constant offsets in pitch and yaw left after bias correction", EffectKind::kInstrument, ModelRole::kOffsetColumns, "none");
    const std::string why = "a bias-corrected record keeps at most a fraction of the lever's field of view as an "
                            "offset; beyond 50 mrad the bias correction itself failed";
    e.params = {{"bias_pitch_mrad", "mrad", 0.0, 0.0, true, -50.0, 50.0, why, "a pitch offset", {}},
                {"bias_yaw_mrad", "mrad", 0.0, 0.0, true, -50.0, 50.0, why, "a yaw offset", {}}};
    e.sim_flag = "--sensor-bias-mrad";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kSpinRateDrift, "spin_rate_drift", "spin rate changing linearly (spin torque T_A, Eq. 2)", EffectKind::kRocket, ModelRole::kDynamics, "none");
    e.params = {{"spin_accel_rad_s2", "rad/s^2", 0.0, 0.5, false, -1000.0, 1000.0,
                 "1000 rad/s^2 changes a GEM rocket's spin (35-50 rad/s) by its whole value within 50 ms: a motor "
                 "or fin failure, not a spin torque",
                 "a spin acceleration", linear_grid(10.0, 30)}};
    e.set_dynamics = [](std::span<const double> x, EffectDynamics& d) { d.spin_accel_rad_s2 = x[0]; };
    e.time_varying = true;
    e.nonlinear = [](std::span<const double> x, Rocket& rocket, NonlinearOptions& o) {
      o.spin_torque_N_m = derive(rocket).I_A_kg_m2 * x[0];  // Eq. (2)
    };
    e.sim_flag = "--spin-accel-rad-s2";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kJointStiffness, "joint_stiffness", "joint stiffness differs from the rocket file's", EffectKind::kRocket, ModelRole::kDynamics, "none");
    e.params = {{"stiffness_factor", "1", 1.0, 1e-4, false, 0.25, 4.0,
                 "the bending frequency goes as the root of the stiffness: outside a factor 4 it is more than "
                 "doubled or halved, another joint than the rocket file's",
                 "a stiffness factor", log_grid(0.6, 1.7, 105)}};
    e.set_dynamics = [](std::span<const double> x, EffectDynamics& d) { d.stiffness_factor = x[0]; };
    e.nonlinear = [](std::span<const double> x, Rocket& rocket, NonlinearOptions&) {
      rocket.stiffness_N_m_per_rad *= x[0];  // §3
    };
    e.sim_flag = "--stiffness-factor";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kJointDamping, "joint_damping", "joint damping differs from the rocket file's", EffectKind::kRocket, ModelRole::kDynamics, "none");
    e.params = {{"damping_factor", "1", 1.0, 1e-3, false, 0.0, 100.0,
                 "a joint cannot put energy in (a factor below 0); a hundred times the file's damping makes the "
                 "bending mode overdamped on either rocket",
                 "a damping factor", log_grid(0.1, 30.0, 40)}};
    e.set_dynamics = [](std::span<const double> x, EffectDynamics& d) { d.damping_factor = x[0]; };
    e.nonlinear = [](std::span<const double> x, Rocket& rocket, NonlinearOptions&) {
      rocket.damping_N_m_s_per_rad *= x[0];  // §4
    };
    e.sim_flag = "--damping-factor";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kLauncherRate, "launcher_rate", "extra rigid-body transverse rate at EOG (launcher motion)", EffectKind::kRocket, ModelRole::kStateColumns, "launcher_rate");
    const std::string why = "the launcher's tip-off: a rate of 2 rad/s turns the rocket by a tenth of a radian "
                            "within 50 ms of EOG, far beyond what a launcher leaves";
    e.params = {{"launcher_rate_y_mrad_s", "mrad/s", 0.0, 0.0, true, -2000.0, 2000.0, why, "a launcher pitch rate", {}},
                {"launcher_rate_z_mrad_s", "mrad/s", 0.0, 0.0, true, -2000.0, 2000.0, why, "a launcher yaw rate", {}}};
    e.momentum = launcher_momentum;
    e.state_inputs = launcher_inputs;
    e.nonlinear = [](std::span<const double> x, Rocket&, NonlinearOptions& o) {
      o.launcher_rate_rad_s = 1e-3 * Eigen::Vector2d(x[0], x[1]);
    };
    e.sim_flag = "--launcher-rate-mrad-s";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kDynamicImbalance, "dynamic_imbalance", "forward body's principal axes tilted from its axis", EffectKind::kRocket, ModelRole::kStateColumns, "dynamic_imbalance");
    const std::string why = "the closed form is linear in the tilt: at 100 mrad sin and tan differ from the angle "
                            "by 0.3-0.7%, and a principal axis that far off is a mis-built forward body";
    e.params = {{"imbalance_y_mrad", "mrad", 0.0, 0.0, true, -100.0, 100.0, why, "an imbalance tilt about y", {}},
                {"imbalance_z_mrad", "mrad", 0.0, 0.0, true, -100.0, 100.0, why, "an imbalance tilt about z", {}}};
    e.momentum = imbalance_momentum;
    e.state_inputs = imbalance_inputs;
    e.forcing_follows_spin = true;
    e.nonlinear = [](std::span<const double> x, Rocket&, NonlinearOptions& o) {
      o.imbalance_rad = 1e-3 * Eigen::Vector2d(x[0], x[1]);
    };
    e.sim_flag = "--imbalance-rad";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kAeroMoment, "aero_moment", "static aerodynamic moment growing as t^2 times angle of attack", EffectKind::kRocket, ModelRole::kDynamics, "none");
    e.params = {{"aero_k_N_m_per_rad_s2", "N m/(rad s^2)", 0.0, 10.0, false, -1e7, 1e7,
                 "1e7 N m/(rad s^2) is a moment of 1e6 N m per radian 0.3 s after EOG, orders beyond the "
                 "weathercock moment of a rocket of this size at the speed it has then",
                 "an aerodynamic moment coefficient", {}}};
    e.set_dynamics = [](std::span<const double> x, EffectDynamics& d) { d.aero_k = x[0]; };
    e.time_varying = true;
    e.nonlinear = [](std::span<const double> x, Rocket&, NonlinearOptions& o) { o.aero_k_N_m_per_rad_s2 = x[0]; };
    e.sim_flag = "--aero-k";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kEogTimeOffset, "eog_time_offset", "data clock offset from the true end-of-guidance", EffectKind::kInstrument, ModelRole::kTimeMap, "none");
    e.params = {{"eog_offset_ms", "ms", 0.0, 1e-3, false, -15.0, 15.0,
                 "the guidance sequence times EOG to a few ms; beyond 15 ms (two body-frame bending periods of a "
                 "GEM rocket) the record was cut at another event than EOG, not timed late",
                 "an EOG time offset", eog_offset_grid()}};
    e.time_map = eog_time_map;
    e.stage = 3;
    e.sim_flag = "--eog-offset-ms";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kClockScale, "clock_scale", "the lever's time base runs fast or slow: true time = (1 + e) x file time", EffectKind::kInstrument, ModelRole::kTimeMap, "none");
    // A clock error e drifts the bending phase by e x (cycles in the record): 0.25% steps keep
    // it within 0.04 cycle of the truth for 250 ms of 120 Hz body-frame bending.
    e.params = {{"clock_scale", "1", 0.0, 1e-6, false, -0.1, 0.1,
                 "a crystal clock errs by ppm, a film transport or an RC time base by a few percent; a time base "
                 "10% off is a wrong sample rate in the file, not a clock error",
                 "a clock scale error", linear_grid(0.0025, 20)}};
    e.time_map = clock_time_map;
    e.stage = 2;
    e.sim_flag = "--clock-scale";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kChannelGain, "channel_gain", "pitch and yaw scale factors differ: pitch x (1 + g), yaw x (1 - g)", EffectKind::kInstrument, ModelRole::kReading, "none");
    e.params = {{"gain_difference", "1", 0.0, 1e-5, false, -0.3, 0.3,
                 "the channels are calibrated to a few percent; a difference of 0.3 (one channel reading 1.9 times "
                 "the other) is a failed channel, and beyond 1 a channel reads inverted",
                 "a gain difference", {}}};
    e.read = read_gains;
    e.stage = 2;
    e.sim_flag = "--channel-gain";
    e.report_note = "  note: only the difference of the channel gains is seen; a gain common to both scales every angle,\n"
                    "        rate and misalignment above (and the mallaunch rate) by that gain, unseen.\n";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kAxisSkew, "axis_skew", "the lever's pitch and yaw axes are not perpendicular (90 deg - skew)", EffectKind::kInstrument, ModelRole::kReading, "none");
    e.params = {{"axis_skew_mrad", "mrad", 0.0, 1e-2, false, -300.0, 300.0,
                 "the mount sets the lever's axes square to some mrad; 300 mrad (17 degrees) is a mis-assembled "
                 "lever, not a mounting tolerance",
                 "an axis skew", {}}};
    e.read = read_skewed;
    e.stage = 1;
    e.sim_flag = "--axis-skew-mrad";
    e.report_note = "  note: only the skew of the lever axes is seen; a rotation common to both axes turns the nose\n"
                    "        angles, rates and misalignment above by that angle about the launch line, unseen.\n";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kOutliers, "outliers", "isolated bad samples (a data defect): named and left out of the fit", EffectKind::kDataDefect, ModelRole::kWorkflow, "none");
    e.sim_flag = "--outliers";
    c.push_back(e);
  }
  {
    EffectInfo e = entry(Effect::kChannelDelay, "channel_delay",
                         "one channel's time tags late against the other's: yaw read at tag - delta (commutated telemetry)",
                         EffectKind::kInstrument, ModelRole::kTimeMap, "none");
    e.params = {{"channel_delay_ms", "ms", 0.0, 1e-3, false, -5.0, 5.0,
                 "commutated telemetry reads the two channels of a frame within one sample interval (1-2.5 ms on "
                 "these levers); 5 ms is two frames or more, another channel's frame rather than a delay",
                 "a channel delay", linear_grid(0.25, 19)}};
    e.time_map = effects::channel_delay_time_map;
    e.stage = 1;
    e.sim_flag = "--channel-delay-ms";
    c.push_back(e);
  }
  return c;
}

}  // namespace

const std::vector<EffectInfo>& effect_catalog() {
  static const std::vector<EffectInfo> catalog = [] {
    std::vector<EffectInfo> c = make_catalog();
    for (std::size_t i = 0; i < c.size(); ++i)
      if (static_cast<std::size_t>(c[i].effect) != i) throw ModelError("effect catalog: entries out of enum order");
    return c;
  }();
  return catalog;
}

int effect_count() { return static_cast<int>(effect_catalog().size()); }

bool is_data_defect(Effect effect) { return effect_info(effect).kind == EffectKind::kDataDefect; }

Effect outliers_effect() {
  for (const EffectInfo& info : effect_catalog())
    if (info.kind == EffectKind::kDataDefect) return info.effect;
  throw ModelError("effect catalog: no data defect");
}

const EffectInfo& effect_info(Effect effect) { return effect_catalog().at(static_cast<std::size_t>(effect)); }

std::optional<Effect> effect_from_name(std::string_view name) {
  for (const EffectInfo& info : effect_catalog())
    if (info.name == name) return info.effect;
  return std::nullopt;
}

CatalogParam catalog_param(std::string_view name) {
  for (const EffectInfo& info : effect_catalog())
    for (std::size_t i = 0; i < info.params.size(); ++i)
      if (info.params[i].name == name) return {&info, i};
  throw ModelError(fmt::format("'{}' is not a parameter of any catalog effect", name));
}

std::optional<RangeRefusal> range_refusal(const std::vector<ExtendedParamInfo>& params, const Eigen::VectorXd& theta) {
  for (std::size_t i = 0; i < params.size(); ++i) {
    if (params[i].effect < 0) continue;  // the six base parameters have no catalog range
    const CatalogParam c = catalog_param(params[i].name);
    const EffectParam& p = c.param();
    const double x = theta(static_cast<Eigen::Index>(i));
    if (p.lower < x && x < p.upper) continue;
    RangeRefusal r;
    r.effect = c.entry->effect;
    r.parameter = p.name;
    r.unit = p.unit;
    r.value = x;
    r.lower = p.lower;
    r.upper = p.upper;
    const std::string unit = p.unit == "1" ? std::string() : " " + p.unit;
    r.sentence = fmt::format("{} would need {} of {:.3g}{}: not {} (its range is {:g} to {:g}{})", c.entry->name,
                             p.words, x, unit,
                             c.entry->kind == EffectKind::kInstrument ? "an instrument error of this kind"
                                                                       : "the physics of a rocket of this kind",
                             p.lower, p.upper, unit);
    return r;
  }
  return std::nullopt;
}

std::vector<std::string> catalog_entry_problems(const EffectInfo& e) {
  std::vector<std::string> out;
  const std::string who = e.name.empty() ? std::string("an unnamed effect") : e.name;
  auto problem = [&](const std::string& what) { out.push_back(who + ": " + what); };
  if (e.name.empty()) problem("no name");
  if (e.summary.empty()) problem("no summary for the report");
  if (e.kind == EffectKind::kUnstated) problem("no kind (rocket physics, instrument or data defect)");
  if (e.role == ModelRole::kUnstated) problem("no statement of how it enters the model");
  const bool workflow = e.role == ModelRole::kWorkflow;
  if ((e.kind == EffectKind::kDataDefect) != workflow) problem("a data defect, and only a data defect, is handled by the workflow");
  if (workflow != e.params.empty()) problem("an effect of the model needs parameters, one of the workflow none");
  const bool linear_role = e.role == ModelRole::kOffsetColumns || e.role == ModelRole::kStateColumns;
  for (const EffectParam& p : e.params) {
    const std::string at = "parameter '" + p.name + "': ";
    if (p.name.empty()) problem("a parameter without a name");
    if (p.unit.empty()) problem(at + "no unit");
    if (p.words.empty()) problem(at + "no words for the report");
    if (p.range_reason.empty()) problem(at + "no reason for its physical range");
    if (!(std::isfinite(p.neutral) && p.lower < p.neutral && p.neutral < p.upper))
      problem(at + fmt::format("neutral value {} not strictly inside its range [{}, {}]", p.neutral, p.lower, p.upper));
    if (!(std::isfinite(p.lower) && std::isfinite(p.upper))) problem(at + "an unbounded range");
    if (p.linear != linear_role) problem(at + "linear exactly when its effect adds columns");
    if (!p.linear && !(p.fd_step > 0.0)) problem(at + "a nonlinear parameter needs a positive finite-difference step");
    // A grid may reach beyond the range, so that a value there is fitted where it is and refused
    // rather than aliased into the range, but not beyond three times the range about neutral.
    const double reach = 3.0 * std::max(p.upper - p.neutral, p.neutral - p.lower);
    for (double g : p.locating_grid)
      if (!(std::abs(g - p.neutral) <= reach))
        problem(at + fmt::format("locating grid point {} beyond three times its range", g));
  }
  if (e.momentum_source.empty()) problem("no momentum source: name it, or state \"none\"");
  if ((e.momentum_source == "none") == (e.momentum != nullptr))
    problem("a momentum map exactly when the momentum source is not \"none\"");
  if (e.momentum != nullptr && !linear_role) problem("only linear parameters carry momentum across EOG");
  switch (e.role) {
    case ModelRole::kOffsetColumns:
      if (e.params.size() > 2) problem("offset columns: one parameter per channel (pitch, yaw)");
      break;
    case ModelRole::kStateColumns:
      if (e.state_inputs == nullptr) problem("state columns without their inputs of Eq. (1)");
      break;
    case ModelRole::kDynamics:
      if (e.set_dynamics == nullptr) problem("dynamics without a setter");
      break;
    case ModelRole::kTimeMap:
      if (e.time_map == nullptr) problem("a time map without its map");
      if (e.stage <= 0) problem("a time map without its stage on the signal path");
      break;
    case ModelRole::kReading:
      if (e.read == nullptr) problem("a reading without its map");
      if (e.stage <= 0) problem("a reading without its stage on the signal path");
      break;
    case ModelRole::kWorkflow:
    case ModelRole::kUnstated: break;
  }
  if (e.kind == EffectKind::kRocket && e.nonlinear == nullptr)
    problem("a rocket effect without its switch in the nonlinear simulation");
  if (e.kind != EffectKind::kRocket && e.nonlinear != nullptr)
    problem("only a rocket effect enters the nonlinear simulation's equations");
  if (e.kind == EffectKind::kRocket && (e.role == ModelRole::kTimeMap || e.role == ModelRole::kReading))
    problem("a time map or a reading is the instrument's");
  if (e.sim_flag.size() < 3 || e.sim_flag.rfind("--", 0) != 0) problem("no lever-sim flag that simulates it");
  return out;
}

}  // namespace lever
