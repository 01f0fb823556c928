#pragma once
// Synthetic optical-lever flights: the library side of `lever-sim`. A flight is the nose
// pitch and yaw of the closed-form two-body model or of the nonlinear simulation, sampled
// on a regular grid after EOG, with optional Gaussian noise, as a lever-csv v1 record.

#include <cstdint>
#include <optional>
#include <string>

#include "lever/lever_csv.hpp"
#include "lever/rocket.hpp"
#include "lever/two_body.hpp"

namespace lever {

enum class SimModel { kClosedForm, kNonlinear };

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
};

/// Simulate the flight. Throws ModelError for a request that makes no sense
/// (non-positive dt, t_end < 0, negative noise, more than 10 million samples).
LeverRecord simulate_flight(const SimRequest& request);

}  // namespace lever
