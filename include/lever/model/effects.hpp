#pragma once
// The catalog of physical effects that the base two-body fit leaves out, each a model
// extension with its own parameters (physics and signatures in docs/diagnose.md).
//
// An extended model predicts the nose angles from a parameter vector
//   theta = [ linear parameters | nonlinear parameters ]
// The prediction is linear in the first block for fixed values of the second:
//   nose = G(nonlinear) * linear,
// where G holds influence functions: of the six base parameters and of the linear effects
// (sensor bias, launcher rate, dynamic imbalance). The nonlinear parameters (spin
// acceleration, stiffness and damping factors, aerodynamic coefficient, EOG time offset,
// clock scale, channel gain difference, axis skew) change G itself. Effects whose dynamics are time-varying (spin drift, aero moment) are
// integrated numerically (a Taylor series of the linear time-varying Eq. (1), docs/diagnose.md §T); all others use
// the closed form.
//
// Units of theta ("fit units"): angles and misalignments mrad, rates mrad/s, then each
// effect's own unit (EffectParam::unit). Predictions are in mrad.

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

/// The catalog's effects. The value of each is the index of its entry in effect_catalog() (the
/// table's order, which is also theta's order); nothing else about an effect follows from it:
/// its kind, parameters and behaviour are the entry's (EffectInfo below).
enum class Effect : int {
  kSensorBias = 0,
  kSpinRateDrift,
  kJointStiffness,
  kJointDamping,
  kLauncherRate,
  kDynamicImbalance,
  kAeroMoment,
  kEogTimeOffset,
  kClockScale,
  kChannelGain,
  kAxisSkew,
  kOutliers,
  kChannelDelay,
};

/// What an effect is a defect of (docs/diagnose.md "Adding an effect").
enum class EffectKind {
  kUnstated,    ///< an entry that forgot to say (catalog_entry_problems refuses it)
  kRocket,      ///< the rocket's physics: enters the nonlinear simulation's equations
  kInstrument,  ///< the lever and its data: acts on the closed form and the simulation alike
  kDataDefect,  ///< no model parameters: handled by the workflow (outliers)
};

/// How an effect enters the extended model's prediction.
enum class ModelRole {
  kUnstated,       ///< an entry that forgot to say (catalog_entry_problems refuses it)
  kOffsetColumns,  ///< linear: parameter k is a constant added to channel k (pitch, yaw)
  kStateColumns,   ///< linear: inputs of Eq. (1) through the two-body dynamics (EffectInfo::state_inputs)
  kDynamics,       ///< nonlinear: changes the rocket's dynamics (EffectInfo::set_dynamics)
  kTimeMap,        ///< nonlinear: maps a channel's file time to its true time (EffectInfo::time_map)
  kReading,        ///< nonlinear: maps the true nose angles to the channels' readings (EffectInfo::read)
  kWorkflow,       ///< none: the workflow handles it (a data defect)
};

/// The rocket dynamics that the nonlinear parameters of kDynamics effects set: the joint's
/// spring and damper factors and the time-varying torques (docs/diagnose.md §2-§4, §7).
struct EffectDynamics {
  double spin_accel_rad_s2 = 0.0;
  double stiffness_factor = 1.0;
  double damping_factor = 1.0;
  double aero_k = 0.0;
  bool operator==(const EffectDynamics&) const = default;
};

/// Which channel a time map acts on.
enum class LeverChannel { kPitch, kYaw };

struct EffectParam {
  std::string name;  ///< e.g. "bias_pitch_mrad"
  std::string unit;
  double neutral;    ///< value at which the effect is absent
  double fd_step;    ///< finite-difference step (nonlinear parameters only)
  bool linear;       ///< enters the prediction linearly
  /// The physical range (docs/diagnose.md "Physical ranges"): an estimate at or beyond either
  /// end is no explanation of a record. The neutral value lies strictly inside.
  double lower;
  double upper;
  std::string range_reason;  ///< why the range ends where it does, in a sentence
  std::string words;         ///< the quantity in words, e.g. "a gain difference"
  /// The values a new (still neutral) nonlinear parameter is tried at before the joint
  /// refinement (docs/diagnose.md §G); empty where the response is smooth.
  std::vector<double> locating_grid;
};

/// Angular momentum across EOG carried by an effect's linear parameters (docs/diagnose.md §M):
/// the transverse angular momentum over I_T, (pitch, yaw) mrad/s, per unit of each parameter.
using MomentumMap = Eigen::MatrixXd (*)(const Rocket& rocket);

/// The rocket-physics parameters of an effect (fit units) put into the nonlinear two-body
/// simulation: its rocket and options (linearisation.hpp).
struct NonlinearOptions;
using NonlinearSwitch = void (*)(std::span<const double> values, Rocket& rocket, NonlinearOptions& options);

struct EffectInfo {
  Effect effect{};
  std::string name;     ///< the issue's name, e.g. "sensor_bias"
  std::string summary;  ///< one line for reports
  std::vector<EffectParam> params;
  EffectKind kind = EffectKind::kUnstated;
  ModelRole role = ModelRole::kUnstated;
  /// The source name of the momentum it carries across EOG, or "none" (stated, never implied).
  std::string momentum_source;
  MomentumMap momentum = nullptr;  ///< set exactly when momentum_source is not "none"
  /// kStateColumns: the inputs of Eq. (1), one per parameter, for the rocket at this spin.
  std::vector<LinearInput> (*state_inputs)(const Rocket& rocket, double spin_rad_s) = nullptr;
  /// kDynamics: the parameters' values put into the dynamics.
  void (*set_dynamics)(std::span<const double> values, EffectDynamics& dynamics) = nullptr;
  /// kDynamics: the dynamics vary in time, so the model integrates them (§T).
  bool time_varying = false;
  /// kStateColumns: the inputs' forcing grows as the spin squared (the time-varying path
  /// follows it when the spin drifts, §6).
  bool forcing_follows_spin = false;
  /// kTimeMap: a channel's times mapped in place; `ms` is one millisecond in the times' unit.
  void (*time_map)(std::span<const double> values, LeverChannel channel, std::span<double> t, double ms) = nullptr;
  /// kReading: the nose angles (rows: instants, columns: inputs) turned into readings in place.
  void (*read)(std::span<const double> values, Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) = nullptr;
  /// kTimeMap and kReading: where on the lever's signal path the map acts, from the rocket
  /// outward (1 nearest the rocket; docs/diagnose.md "Adding an effect"). Maps run in this order.
  int stage = 0;
  /// kRocket: the parameters put into the nonlinear simulation (its `--` flags in lever-sim).
  NonlinearSwitch nonlinear = nullptr;
  /// The lever-sim flag that puts the effect into a simulated record, e.g. "--sensor-bias-mrad".
  std::string sim_flag;
  /// Words the report adds when the effect is named (what it cannot see), or "".
  std::string report_note;
};

/// All effects, in the order of the Effect enum.
const std::vector<EffectInfo>& effect_catalog();
const EffectInfo& effect_info(Effect effect);
std::optional<Effect> effect_from_name(std::string_view name);
/// The number of effects: the size of the table.
int effect_count();
/// A data defect (no model parameters; the workflow handles it).
bool is_data_defect(Effect effect);
/// The catalog's data defect the workflow looks for: isolated bad samples (docs/diagnose.md §12).
Effect outliers_effect();

/// What a catalog entry lacks or gets wrong (kind, units, ranges and neutral values, a
/// momentum source or "none", how the model and the simulation switch it on), one sentence
/// each; empty for a complete entry.
std::vector<std::string> catalog_entry_problems(const EffectInfo& entry);

/// The entry and the index within it of a catalog parameter; throws ModelError naming the
/// parameter when no effect has it (a misspelt name is an error, never a neutral value).
struct CatalogParam {
  const EffectInfo* entry;
  std::size_t index;
  const EffectParam& param() const { return entry->params[index]; }
};
CatalogParam catalog_param(std::string_view name);

/// One parameter of an extended model, for reports.
struct ExtendedParamInfo {
  std::string name;
  std::string unit;
  int effect = -1;  ///< index of the Effect, or -1 for the six base parameters
  bool linear = true;
  double neutral = 0.0;
  double fd_step = 0.0;
};

/// An estimate at or beyond its parameter's physical range (docs/diagnose.md "Physical
/// ranges"): never an explanation of a record.
struct RangeRefusal {
  Effect effect{};
  std::string parameter;
  std::string unit;
  double value = 0.0, lower = 0.0, upper = 0.0;
  /// e.g. "channel_gain would need a gain difference of -31.2: not an instrument error of this kind"
  std::string sentence;
};

/// The first effect parameter of an extended model's layout whose value in theta is at or
/// beyond its physical range (or not a number), or nothing when every one is inside.
std::optional<RangeRefusal> range_refusal(const std::vector<ExtendedParamInfo>& params, const Eigen::VectorXd& theta);

/// How the time-varying effects' design matrices are computed (docs/diagnose.md §T): by a
/// Taylor series in body-1 axes (exact to rounding; the default), or by the fixed-step RK4 in
/// ground axes that the workflow used first (kept as the reference the fast path is tested
/// against).
enum class TimeVaryingIntegrator { kTaylor, kRk4Reference };

class ExtendedModel {
 public:
  /// Effects are kept in catalog order whatever the order given; duplicates are dropped.
  ExtendedModel(const Rocket& rocket, std::vector<Effect> effects);

  const Rocket& rocket() const { return rocket_; }
  const std::vector<Effect>& effects() const { return effects_; }
  bool time_varying() const { return time_varying_; }
  TimeVaryingIntegrator integrator() const { return integrator_; }
  void set_integrator(TimeVaryingIntegrator integrator) { integrator_ = integrator; }

  int num_params() const { return static_cast<int>(params_.size()); }
  int num_linear() const { return num_linear_; }
  int num_nonlinear() const { return num_params() - num_linear_; }
  const std::vector<ExtendedParamInfo>& params() const { return params_; }
  /// Index in theta of a named parameter, or -1 when its effect is not in the model; throws
  /// ModelError for a name no catalog effect has.
  int index_of(std::string_view name) const;

  /// theta for the base parameters p (SI) with every effect at its neutral value.
  Eigen::VectorXd neutral_theta(const Params& base_si) const;

  /// The design matrices G for the nonlinear parameters nl (size num_nonlinear()): rows are
  /// the sample times (seconds after the file's t_eog), columns the linear parameters.
  void design(const Eigen::VectorXd& nl, std::span<const double> pitch_t_s, std::span<const double> yaw_t_s,
              Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) const;

  /// The transverse angular momentum of the whole rocket at EOG over I_T, (pitch, yaw) in
  /// mrad/s, as a linear map of theta's linear block: 2 x num_linear() (docs/diagnose.md §M).
  /// The nonlinear parameters do not enter: the momentum at EOG is set by the state and the
  /// inertias, not by the joint's spring and damper, the spin's drift or the lever's clock.
  Eigen::MatrixXd transverse_rate_map() const;

  /// Nose angles in mrad for theta.
  void predict(const Eigen::VectorXd& theta, std::span<const double> pitch_t_s,
               std::span<const double> yaw_t_s, Eigen::VectorXd& pitch_mrad, Eigen::VectorXd& yaw_mrad) const;

 private:
  // The nonlinear parameters as the model uses them: the dynamics they set, and the time maps
  // and readings of the instrument effects, each with its entry's values, in stage order.
  struct Step {
    const EffectInfo* entry;
    std::vector<double> values;
  };
  struct NonlinearValues {
    EffectDynamics dyn;
    std::vector<Step> time_maps, readings;
  };
  NonlinearValues unpack(const Eigen::VectorXd& nl) const;
  // Linear inputs of Eq. (1) for the model-state columns (base, launcher rate, imbalance),
  // for the rocket of `base` (its joint); bias columns are added separately.
  std::vector<LinearInput> state_inputs(const TwoBodyModel& base, double spin_rad_s) const;
  // The two-body model of these dynamics' joint: the shared nominal one when the joint is
  // the rocket's. It takes no lock of this model's caches, so it may be called holding them.
  std::shared_ptr<const TwoBodyModel> joint_model(const NonlinearValues& v) const;
  struct ClosedForm;
  std::shared_ptr<const ClosedForm> closed_form(const NonlinearValues& v) const;
  void design_closed_form(const NonlinearValues& v, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                          Eigen::MatrixXd& yaw) const;
  void design_time_varying(const NonlinearValues& v, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                           Eigen::MatrixXd& yaw) const;
  struct TimeVaryingSystem;
  TimeVaryingSystem time_varying_system(const NonlinearValues& v) const;
  static void integrate_rk4(const TimeVaryingSystem& sys, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                            Eigen::MatrixXd& yaw);
  void integrate_taylor(const NonlinearValues& v, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                        Eigen::MatrixXd& yaw) const;
  // The Taylor path's series of the last few sets of dynamics (docs/diagnose.md §T, "Reuse"):
  // a design that changes only the time map or the instrument reads off a kept series. A copy
  // of a model starts with none; design() may be called from several threads (it locks).
  struct TaylorSolution;
  struct TaylorCache {
    struct Impl;
    std::unique_ptr<Impl> impl;
    TaylorCache();
    ~TaylorCache();
    TaylorCache(const TaylorCache&);
    TaylorCache& operator=(const TaylorCache&);
  };
  TaylorSolution& taylor_solution(const NonlinearValues& v) const;  // with the cache locked
  struct Prepared;
  const Prepared& prepared_system(const NonlinearValues& v) const;  // with the cache locked

  Rocket rocket_;
  std::vector<Effect> effects_;
  std::vector<ExtendedParamInfo> params_;
  int num_linear_ = 0;
  int num_state_columns_ = 0;  // base 6 + the kStateColumns effects' columns (those active)
  bool time_varying_ = false;
  TimeVaryingIntegrator integrator_ = TimeVaryingIntegrator::kTaylor;
  mutable TaylorCache taylor_cache_;
};

/// Integration step of the time-varying path, s (RK4; 0.05 ms keeps its error near 1e-7
/// of the response for the GEM rockets' 120 Hz body-frame bending).
inline constexpr double kTimeVaryingStep_s = 0.05e-3;

/// Step of the Taylor path, s, and the most terms its series may need (docs/diagnose.md §T).
inline constexpr double kTaylorStep_s = 8e-3;
inline constexpr std::size_t kTaylorMaxOrder = 120;
/// How many sets of dynamics the Taylor path keeps the series of: a central-difference
/// Jacobian in two nonlinear parameters needs the centre's series after the first pair.
inline constexpr std::size_t kTaylorCachedSeries = 4;

}  // namespace lever
