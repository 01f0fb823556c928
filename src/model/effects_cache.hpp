// Private to src/model: what effects.cpp and effects_integrators.cpp share of ExtendedModel.
#pragma once

#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "lever/model/effects.hpp"

namespace lever {

// The kept series and set-ups of a model (docs/diagnose.md §T, "Reuse"); design() may be
// called from several threads, so they are reached under the lock.
struct ExtendedModel::TaylorCache::Impl {
  std::mutex mutex;
  std::vector<std::unique_ptr<TaylorSolution>> solutions;  // the most recently used last
  std::unique_ptr<Prepared> prepared;                      // of the last joint seen
  std::shared_ptr<const ClosedForm> closed_form;           // of the last joint seen
};

// The closed form of one joint and its inputs (docs/diagnose.md §3-§4). Kept for the last
// joint: the clock-offset, clock-scale, gain and skew grids and their central differences keep
// it, and each TwoBodyModel costs an eigendecomposition. The nominal joint's model is the
// process's shared one (shared_two_body_model), so the candidates of a diagnosis build it once.
struct ExtendedModel::ClosedForm {
  double stiffness_factor, damping_factor;
  std::shared_ptr<const TwoBodyModel> model;
  std::vector<LinearInput> inputs;
};

namespace detail {
// The transverse forcing per unit principal-axis tilt of body 2 (docs/diagnose.md §6).
std::pair<Vector6, Vector6> imbalance_forcing(const Rocket& rocket, double spin_rad_s);
}  // namespace detail

}  // namespace lever
