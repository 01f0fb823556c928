#pragma once
// Synthetic optical-lever flights: the library side of `lever-sim`. A flight is the nose
// pitch and yaw of the closed-form two-body model or of the nonlinear simulation, sampled
// on a regular grid after EOG, with optional Gaussian noise, as a lever-csv v1 record.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "lever/io/lever_csv.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

enum class SimModel { kClosedForm, kNonlinear, kModal };

/// Instrument effects of the catalog set by parameter name, in fit units (effects.hpp), and
/// applied to the simulated samples by their entries' own time maps and readings: the same
/// code the extended model applies them with.
struct CatalogInstrument {
  struct Setting {
    const EffectInfo* entry = nullptr;
    std::vector<double> values;  ///< every parameter of the entry, neutral unless set
  };
  std::vector<Setting> settings;  ///< one per effect set, in the order first set
  /// Throws ModelError naming the parameter when it is no instrument effect's time map or
  /// reading parameter, or the value is not finite.
  void set(std::string_view param, double value);
  bool any() const;  ///< some value differs from its neutral one
};

/// Physics put into the truth without marking it in the file (docs/diagnose.md).
/// Every default is neutral. The nonlinear model puts each into its own equations; the
/// closed-form model uses the extended linear model of effects.hpp.
struct HiddenEffects {
  Eigen::Vector2d sensor_bias_mrad = Eigen::Vector2d::Zero();  ///< added to pitch, yaw samples
  double spin_accel_rad_s2 = 0.0;   ///< dOmega1/dt from a spin torque T_A = I_A a (Eq. 2)
  double stiffness_factor = 1.0;    ///< true k = factor x rocket file's k
  double damping_factor = 1.0;      ///< true c = factor x rocket file's c
  Eigen::Vector2d launcher_rate_mrad_s = Eigen::Vector2d::Zero();  ///< extra rigid rate at EOG (Y, Z)
  double imbalance_rad = 0.0;       ///< tilt of body 2's principal axes
  double imbalance_phase_rad = 0.0; ///< direction of that tilt in body-2 axes (0: about y2)
  double aero_k = 0.0;              ///< static aero moment K t^2 x angle of attack, N m/(rad s^2)
  double eog_offset_ms = 0.0;       ///< the true EOG happened this long before the file's t = 0
  // The instrument (docs/diagnose.md §9-§12): applied to the samples by every model.
  double clock_scale = 0.0;         ///< e: true time = (1 + e) x file time
  Eigen::Vector2d channel_gain = Eigen::Vector2d::Ones();  ///< pitch, yaw scale factors
  double axis_skew_mrad = 0.0;      ///< the lever's axes are 90 deg - skew apart
  int outlier_count = 0;            ///< isolated samples displaced by +-outlier_mrad
  double outlier_mrad = 0.0;
  CatalogInstrument catalog;        ///< the catalog's other instrument effects, by parameter name
  bool any() const;                 ///< any physical (rocket) effect
  bool instrument() const;          ///< any instrument effect
};

struct SimRequest {
  Rocket rocket;
  std::string rocket_ref;  ///< written to `# rocket:` (preset name or path)
  std::string flight = "simulated";
  Params truth = Params::Zero();  ///< SI: rad, rad/s
  double t_end_ms = 250.0;
  double dt_ms = 1.0;
  SimModel model = SimModel::kClosedForm;
  double noise_mrad = 0.0;  ///< standard deviation of independent Gaussian noise per sample
  std::uint64_t seed = 1;
  HiddenEffects hidden;
  // Modal model only (SimModel::kModal, modal_model.hpp): the EOG state is not given but
  // computed from the guidance phase, so truth must have zero nose angles and rates.
  double guidance_ms = 69.7;        ///< time on the launcher before EOG
  double mode1_amplitude_mm = 0.0;  ///< first guidance mode, vertical plane, at the start
  std::string beam_file;            ///< beam v1 TOML; empty: equivalent_beam(rocket)
};

/// Simulate the flight. Throws ModelError for a request that makes no sense
/// (non-positive dt, t_end < 0, negative noise, more than 10 million samples).
LeverRecord simulate_flight(const SimRequest& request);

/// The truth of the mallaunch rate: the transverse angular momentum of the whole rocket about
/// its mass centre right after the true EOG (normal to body 1's axis), over I_T, as (pitch,
/// yaw) rates in mrad/s, from the nonlinear two-body simulation with every hidden physical
/// effect (docs/two-body-model.md §7). The same for any request.model except the modal one,
/// which throws ModelError.
Eigen::Vector2d true_transverse_rate_mrad_s(const SimRequest& request);

}  // namespace lever
