#pragma once
// Values printed in the seed paper that several tests start from.
#include "lever/model/two_body.hpp"

namespace lever::test {

/// Seed paper, "Analysis of Optical Lever Data": the GEM 8 least-squares estimates
/// (Theta_n0, Psi_n0 in rad; dTheta_n0, dPsi_n0 in rad/s; alpha_y, alpha_z in rad).
inline Params paper_gem8_lsq() {
  Params p;
  p << 0.8722e-3, 0.1947e-3, -0.387, 0.1285, 0.685e-3, 3.214e-3;
  return p;
}

}  // namespace lever::test
