// The rocket's named factors (rocket_factors.hpp).
#include "lever/model/rocket_factors.hpp"

#include "lever/errors.hpp"

namespace lever {

namespace {

/// The property behind factor i. The order is that of rocket_factor_names().
double& field(Rocket& r, int i) {
  RigidBody& b = i < 5 ? r.body1 : r.body2;
  switch (i) {
    case 0: case 5: return b.mass_kg;
    case 1: case 6: return b.axial_inertia_kg_m2;
    case 2: case 7: return b.transverse_inertia_kg_m2;
    case 3: case 8: return b.r_m;
    case 4: case 9: return b.l_m;
    case 10: return r.stiffness_N_m_per_rad;
    case 11: return r.damping_N_m_s_per_rad;
    case 12: return r.thrust_N;
    case 13: return r.spin_rate_rad_s;
    default: break;
  }
  throw ModelError("rocket factor index out of range");
}

}  // namespace

const std::array<std::string, kNumRocketFactors>& rocket_factor_names() {
  static const std::array<std::string, kNumRocketFactors> names = {
      "body1_mass", "body1_axial_inertia", "body1_transverse_inertia", "body1_r", "body1_l",
      "body2_mass", "body2_axial_inertia", "body2_transverse_inertia", "body2_r", "body2_l",
      "joint_stiffness", "joint_damping", "thrust", "spin_rate"};
  return names;
}

int rocket_factor_index(std::string_view name) {
  const auto& names = rocket_factor_names();
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return static_cast<int>(i);
  }
  return -1;
}

double rocket_factor_value(const Rocket& rocket, int i) {
  Rocket copy = rocket;  // field() needs a mutable rocket; a Rocket is small
  return field(copy, i);
}

Rocket scale_rocket_factor(const Rocket& rocket, int i, double factor) {
  Rocket r = rocket;
  field(r, i) *= factor;
  return r;
}

bool has_tolerances(const Rocket& rocket) {
  for (const double t : rocket.tolerance) {
    if (t > 0.0) return true;
  }
  return false;
}

}  // namespace lever
