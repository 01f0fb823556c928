#pragma once
// GEM 8's rocket file as text, line for line as datasets/gem8.toml without its comments, so that
// a test can break exactly one line or append a table and know the line numbers.
#include <string>

namespace lever::test {

inline const std::string kGem8Toml = R"(name = "GEM 8"
[body1]
mass_kg = 50.51
axial_inertia_kg_m2 = 0.227
transverse_inertia_kg_m2 = 14.837
r_m = 0.9376
l_m = 0.9376
radius_m = 0.095
[body2]
mass_kg = 64.35
axial_inertia_kg_m2 = 0.194
transverse_inertia_kg_m2 = 5.088
r_m = 0.7393
l_m = -0.3354
radius_m = 0.095
[joint]
stiffness_N_m_per_rad = 1.491e6
damping_N_m_s_per_rad = 13.56
[flight]
thrust_N = 46720.0
spin_rate_rad_s = 188.4956
)";

}  // namespace lever::test
