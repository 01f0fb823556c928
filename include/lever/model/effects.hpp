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

enum class Effect : int {
  kSensorBias = 0,
  kSpinRateDrift,
  kJointStiffness,
  kJointDamping,
  kLauncherRate,
  kDynamicImbalance,
  kAeroMoment,
  kEogTimeOffset,
  // The instrument (docs/diagnose.md §9-§12): the optical lever itself, not the rocket.
  kClockScale,
  kChannelGain,
  kAxisSkew,
  kOutliers,  ///< a data defect with no model parameters: handled by the workflow, not the model
};
inline constexpr int kNumEffects = 12;

struct EffectParam {
  std::string name;  ///< e.g. "bias_pitch_mrad"
  std::string unit;
  double neutral;    ///< value at which the effect is absent
  double fd_step;    ///< finite-difference step (nonlinear parameters only)
  bool linear;       ///< enters the prediction linearly
};

struct EffectInfo {
  Effect effect;
  std::string name;     ///< the issue's name, e.g. "sensor_bias"
  std::string summary;  ///< one line for reports
  std::vector<EffectParam> params;
};

/// All effects, in the order of the Effect enum.
const std::vector<EffectInfo>& effect_catalog();
const EffectInfo& effect_info(Effect effect);
std::optional<Effect> effect_from_name(std::string_view name);

/// One parameter of an extended model, for reports.
struct ExtendedParamInfo {
  std::string name;
  std::string unit;
  int effect = -1;  ///< index of the Effect, or -1 for the six base parameters
  bool linear = true;
  double neutral = 0.0;
  double fd_step = 0.0;
};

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
  /// Index in theta of a named parameter, or -1.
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
  struct NonlinearValues {
    double spin_accel_rad_s2 = 0.0;
    double stiffness_factor = 1.0;
    double damping_factor = 1.0;
    double aero_k = 0.0;
    double eog_offset_ms = 0.0;
    double clock_scale = 0.0;     // e of true time = (1 + e) x file time
    double gain_diff = 0.0;       // g: pitch x (1 + g), yaw x (1 - g)
    double axis_skew_rad = 0.0;   // the lever axes are 90 deg - skew apart
  };
  // §10-§11: the lever's channels as linear maps of the true nose angles (rows: union times).
  void apply_instrument(const NonlinearValues& v, Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) const;
  NonlinearValues unpack(const Eigen::VectorXd& nl) const;
  // Linear inputs of Eq. (1) for the model-state columns (base, launcher rate, imbalance),
  // for a rocket with the given joint; bias columns are added separately.
  std::vector<LinearInput> state_inputs(const Rocket& rocket, double spin_rad_s) const;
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
  int num_state_columns_ = 0;  // base 6 + launcher 2 + imbalance 2 (those active)
  bool has_bias_ = false, has_launcher_ = false, has_imbalance_ = false;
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
