// Rocket v1 TOML text of a rocket (rocket_writer.hpp).
#include "lever/io/rocket_writer.hpp"

#include <sstream>

#include <fmt/format.h>

#include "lever/model/rocket_factors.hpp"

namespace lever {

namespace {

/// A TOML basic string: quotes and backslashes escaped, control characters as \uXXXX.
std::string toml_string(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      out += fmt::format("\\u{:04X}", static_cast<unsigned>(static_cast<unsigned char>(c)));
    } else {
      out += c;
    }
  }
  return out + "\"";
}

/// Shortest round-trip text of a double that TOML reads as a float ("1.0", not "1").
std::string toml_number(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

void body(std::string& out, const char* name, const RigidBody& b) {
  out += fmt::format("[{}]\n", name);
  out += fmt::format("mass_kg = {}\n", toml_number(b.mass_kg));
  out += fmt::format("axial_inertia_kg_m2 = {}\n", toml_number(b.axial_inertia_kg_m2));
  out += fmt::format("transverse_inertia_kg_m2 = {}\n", toml_number(b.transverse_inertia_kg_m2));
  out += fmt::format("r_m = {}\n", toml_number(b.r_m));
  out += fmt::format("l_m = {}\n", toml_number(b.l_m));
  out += fmt::format("radius_m = {}\n", toml_number(b.radius_m));
}

}  // namespace

std::string rocket_toml(const Rocket& r, const std::string& comment) {
  std::string out;
  std::istringstream lines(comment);
  for (std::string line; std::getline(lines, line);) out += "# " + line + "\n";
  out += fmt::format("name = {}\n", toml_string(r.name));
  body(out, "body1", r.body1);
  body(out, "body2", r.body2);
  out += "[joint]\n";
  out += fmt::format("stiffness_N_m_per_rad = {}\n", toml_number(r.stiffness_N_m_per_rad));
  out += fmt::format("damping_N_m_s_per_rad = {}\n", toml_number(r.damping_N_m_s_per_rad));
  out += "[flight]\n";
  out += fmt::format("thrust_N = {}\n", toml_number(r.thrust_N));
  out += fmt::format("spin_rate_rad_s = {}\n", toml_number(r.spin_rate_rad_s));
  if (r.goal_mrad_s) {
    out += "[goal]  # the mallaunch-rate goal of this rocket's flights (docs/goal.md)\n";
    out += fmt::format("mallaunch_rate_mrad_s = {}\n", toml_number(*r.goal_mrad_s));
  }
  if (has_tolerances(r)) {
    out += "[tolerance]  # relative 1-sigma of each property (docs/tolerances.md)\n";
    for (int i = 0; i < kNumRocketFactors; ++i) {
      const double t = r.tolerance[static_cast<std::size_t>(i)];
      if (t > 0.0) out += fmt::format("{} = {}\n", rocket_factor_names()[static_cast<std::size_t>(i)], toml_number(t));
    }
  }
  return out;
}

}  // namespace lever
