// Derived quantities and built-in presets of the rocket module. File loading and
// validation live in rocket_file.cpp.
#include "lever/model/rocket.hpp"

#include <fmt/format.h>

#include "lever/errors.hpp"

namespace lever {

DerivedQuantities derive(const Rocket& r) {
  const RigidBody& b1 = r.body1;
  const RigidBody& b2 = r.body2;
  DerivedQuantities q{};
  q.m_kg = b1.mass_kg + b2.mass_kg;
  q.sigma_kg = b1.mass_kg * b2.mass_kg / q.m_kg;
  q.I_A_kg_m2 = b1.axial_inertia_kg_m2 + b2.axial_inertia_kg_m2;
  // C1 -> C2 distance is l1 + r2 (formats.md); parallel-axis theorem about C.
  const double c1_c2 = b1.l_m + b2.r_m;
  q.I_T_kg_m2 = b1.transverse_inertia_kg_m2 + b2.transverse_inertia_kg_m2 + q.sigma_kg * c1_c2 * c1_c2;
  q.l_C_m = (b1.r_m * b1.mass_kg + (b1.l_m + b1.r_m + b2.r_m) * b2.mass_kg) / q.m_kg;
  q.d1_m = b1.l_m + b1.r_m;
  q.d2_m = b2.l_m + b2.r_m;
  q.d_m = q.d1_m + q.d2_m;
  q.k1 = q.d_m / q.d1_m;
  q.k2 = q.d_m / q.d2_m;
  return q;
}

namespace {
// Same numbers as datasets/gem7.toml and datasets/gem8.toml (a test checks that they agree).
Rocket make_gem7() {
  Rocket r;
  r.name = "GEM 7";
  r.body1 = {50.466, 0.2271, 14.927, 0.9376, 0.9376, 0.095};
  r.body2 = {64.286, 0.1789, 5.274, 0.7393, -0.3354, 0.095};
  r.stiffness_N_m_per_rad = 1.491e6;
  r.damping_N_m_s_per_rad = 13.56;
  r.thrust_N = 46720.0;
  r.spin_rate_rad_s = 47.0;
  return r;
}
Rocket make_gem8() {
  Rocket r;
  r.name = "GEM 8";
  r.body1 = {50.51, 0.227, 14.837, 0.9376, 0.9376, 0.095};
  r.body2 = {64.35, 0.194, 5.088, 0.7393, -0.3354, 0.095};
  r.stiffness_N_m_per_rad = 1.491e6;
  r.damping_N_m_s_per_rad = 13.56;
  r.thrust_N = 46720.0;
  r.spin_rate_rad_s = 188.4956;
  return r;
}
}  // namespace

std::vector<std::string> preset_names() { return {"gem7", "gem8"}; }

Rocket rocket_preset(std::string_view name) {
  if (name == "gem7") return make_gem7();
  if (name == "gem8") return make_gem8();
  throw InputError(std::string(name), 0, 0,
                   fmt::format("no such rocket preset (presets: {})", fmt::join(preset_names(), ", ")));
}

}  // namespace lever
