#pragma once
// Rocket parameters of the two-body model (formats.md section 2, "rocket v1").
//
// Geometry along the undeformed axis, from the seed paper's Fig. 1:
//   P --r1--> C1 --l1--> R --r2--> C2 --l2--> Q
// P is the aft launcher support (thrust acts there), R the joint, Q the forward support.

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace lever {

struct RigidBody {
  double mass_kg = 0.0;
  double axial_inertia_kg_m2 = 0.0;       ///< A_j, about x_j through C_j
  double transverse_inertia_kg_m2 = 0.0;  ///< J_j, about a transverse axis through C_j
  double r_m = 0.0;  ///< body 1: P -> C1; body 2: R -> C2 (along the body axis)
  double l_m = 0.0;  ///< body 1: C1 -> R; body 2: C2 -> Q (negative: Q aft of C2)
  double radius_m = 0.0;
};

/// Number of named rocket factors (model/rocket_factors.hpp).
inline constexpr int kNumRocketFactors = 14;

struct Rocket {
  std::string name;
  RigidBody body1;  ///< aft body (motor)
  RigidBody body2;  ///< forward body (payload)
  double stiffness_N_m_per_rad = 0.0;   ///< k
  double damping_N_m_s_per_rad = 0.0;   ///< c
  double thrust_N = 0.0;                ///< F_T
  double spin_rate_rad_s = 0.0;         ///< Omega_1
  /// Relative 1-sigma of each property, in rocket_factor_names() order (0: taken as exact);
  /// the rocket file's optional [tolerance] table (docs/tolerances.md).
  std::array<double, kNumRocketFactors> tolerance{};
  /// The mallaunch-rate goal of this rocket's flights (mrad/s), the file's optional top-level
  /// `goal_mrad_s`; `--goal-mrad-s` wins, 10 when neither gives one (docs/goal.md).
  std::optional<double> goal_mrad_s;
};

/// The derived quantities of formats.md section 2 (the seed paper's symbols).
struct DerivedQuantities {
  double m_kg;       ///< m = m1 + m2
  double sigma_kg;   ///< sigma = m1 m2 / m (reduced mass)
  double I_A_kg_m2;  ///< I_A = A1 + A2
  double I_T_kg_m2;  ///< I_T = J1 + J2 + sigma (l1 + r2)^2
  double l_C_m;      ///< l_C = [r1 m1 + (l1 + r1 + r2) m2] / m  (P -> C)
  double d1_m;       ///< d1 = l1 + r1 (P -> R)
  double d2_m;       ///< d2 = l2 + r2 (R -> Q)
  double d_m;        ///< d = d1 + d2 (P -> Q)
  double k1;         ///< k1 = d / d1
  double k2;         ///< k2 = d / d2
};

DerivedQuantities derive(const Rocket& rocket);

/// Names of the built-in presets ("gem7", "gem8").
std::vector<std::string> preset_names();

/// The built-in preset, or throws InputError naming the presets.
Rocket rocket_preset(std::string_view name);

/// The rocket file (rocket v1 TOML), `resolve_rocket`, `rocket_for_record`, `validate` and
/// `describe` are io's: lever/io/rocket_file.hpp (src/io/rocket_file.cpp).

}  // namespace lever
