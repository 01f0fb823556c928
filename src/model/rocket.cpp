// Derived quantities and built-in presets of the rocket module. File loading and
// validation live in rocket_file.cpp.
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_fingerprint.hpp"

#include <bit>
#include <cstdint>
#include <string_view>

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

/// FNV-1a, 64 bit: simple, stable across runs and platforms of one byte order.
class Fnv1a {
 public:
  void add(std::string_view bytes) {
    for (const char c : bytes) {
      hash_ ^= static_cast<unsigned char>(c);
      hash_ *= 0x100000001b3ULL;
    }
  }
  void add(std::uint64_t word) {
    for (int i = 0; i < 8; ++i) {
      hash_ ^= (word >> (8 * i)) & 0xffU;
      hash_ *= 0x100000001b3ULL;
    }
  }
  // Bit pattern: 0.0 and -0.0 differ, which can only cause a needless recomputation.
  void add(double value) { add(std::bit_cast<std::uint64_t>(value)); }
  std::uint64_t value() const { return hash_; }

 private:
  std::uint64_t hash_ = 0xcbf29ce484222325ULL;
};

void add_body(Fnv1a& h, const RigidBody& body) {
  // Structured bindings must name every member: adding a field to RigidBody makes this line
  // fail to compile until the field is hashed too (a size static_assert would miss a field
  // that fits into padding, and a separate field table could drift from the struct).
  const auto& [mass, axial, transverse, r, l, radius] = body;
  for (const double v : {mass, axial, transverse, r, l, radius}) h.add(v);
}

}  // namespace

std::uint64_t rocket_fingerprint(const Rocket& rocket) {
  // Same guard as add_body: a new Rocket member stops this from compiling.
  const auto& [name, body1, body2, stiffness, damping, thrust, spin, tolerance, goal] = rocket;
  Fnv1a h;
  h.add(static_cast<std::uint64_t>(name.size()));  // length first: "ab"+"c" != "a"+"bc"
  h.add(std::string_view(name));
  add_body(h, body1);
  add_body(h, body2);
  for (const double v : {stiffness, damping, thrust, spin}) h.add(v);
  for (const double v : tolerance) h.add(v);
  // Only when given, so a rocket without one keeps the fingerprint it always had.
  if (goal) h.add(*goal);
  return h.value();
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
