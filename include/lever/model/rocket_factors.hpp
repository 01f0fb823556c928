#pragma once
// The rocket's named factors: each physical property of the two-body model (masses, inertias,
// lengths, joint stiffness and damping, thrust, spin rate) as a dimensionless factor on the
// rocket file's value (1.01 = 1% more). One vocabulary for the rocket file's [tolerance]
// table (relative 1-sigma per factor) and for the propagation of those tolerances into the
// estimates (estimation/tolerance.hpp). docs/tolerances.md.

#include <array>
#include <string>
#include <string_view>

#include "lever/model/rocket.hpp"

namespace lever {

/// The factor names, in Rocket::tolerance order: body1_mass, body1_axial_inertia,
/// body1_transverse_inertia, body1_r, body1_l, body2_... (the same five), joint_stiffness,
/// joint_damping, thrust, spin_rate. The radii are not factors: the two-body model has none.
const std::array<std::string, kNumRocketFactors>& rocket_factor_names();

/// Index of a factor name, or -1.
int rocket_factor_index(std::string_view name);

/// The rocket's value of factor i (SI, as in the rocket file).
double rocket_factor_value(const Rocket& rocket, int i);

/// The rocket with property i multiplied by `factor` (tolerances kept).
Rocket scale_rocket_factor(const Rocket& rocket, int i, double factor);

/// True when any tolerance is positive.
bool has_tolerances(const Rocket& rocket);

}  // namespace lever
