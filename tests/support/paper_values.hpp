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

/// The same estimates in display units (mrad, mrad/s): the generating values of the shipped
/// datasets/gem8/lever.csv (datasets/gem8/README.md, first table).
inline Params paper_gem8_lsq_display() {
  Params p;
  p << 0.8722, 0.1947, -387.0, 128.5, 0.685, 3.214;
  return p;
}

/// The generating values of datasets/gem8/lever-graphical.csv (display units): the paper's
/// graphical estimate with the least-squares misalignment (datasets/gem8/README.md).
inline Params paper_gem8_graphical_display() {
  Params p;
  p << 0.25, 0.0, -220.0, 140.0, 0.685, 3.214;
  return p;
}

}  // namespace lever::test
