#include "lever/simulate.hpp"

#include <cmath>
#include <random>
#include <vector>

#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/nonlinear_sim.hpp"

namespace lever {

LeverRecord simulate_flight(const SimRequest& request) {
  if (!(request.dt_ms > 0.0) || !std::isfinite(request.dt_ms))
    throw ModelError(fmt::format("--dt-ms must be positive (got {})", request.dt_ms));
  if (!(request.t_end_ms >= 0.0) || !std::isfinite(request.t_end_ms))
    throw ModelError(fmt::format("--t-end-ms must be >= 0 (got {})", request.t_end_ms));
  if (!(request.noise_mrad >= 0.0) || !std::isfinite(request.noise_mrad))
    throw ModelError(fmt::format("--noise-mrad must be >= 0 (got {})", request.noise_mrad));
  const double count = std::floor(request.t_end_ms / request.dt_ms + 1e-9) + 1.0;
  if (count > 1e7) throw ModelError(fmt::format("{:.0f} samples requested: at most 10 million", count));

  std::vector<double> t_s;
  for (int i = 0; i < static_cast<int>(count); ++i) t_s.push_back(i * request.dt_ms * 1e-3);

  std::vector<NoseAngles> nose(t_s.size());
  if (request.model == SimModel::kClosedForm) {
    const TwoBodyModel model(request.rocket);
    for (std::size_t i = 0; i < t_s.size(); ++i) nose[i] = model.nose_angles(request.truth, t_s[i]);
  } else {
    const auto samples = simulate_nonlinear(request.rocket, request.truth, t_s);
    for (std::size_t i = 0; i < t_s.size(); ++i) nose[i] = {samples[i].pitch_rad, samples[i].yaw_rad};
  }

  LeverRecord record;
  record.source = "lever-sim";
  record.flight = request.flight;
  record.rocket_ref = request.rocket_ref;
  record.t_eog_ms = 0.0;
  const char* model_name = request.model == SimModel::kClosedForm ? "closed-form" : "nonlinear";
  record.metadata = {{"flight", record.flight},
                     {"rocket", record.rocket_ref},
                     {"t_eog_ms", "0.0"},
                     {"note", fmt::format("bias-corrected; simulated by lever-sim ({} model, noise {} mrad, seed {})",
                                          model_name, request.noise_mrad, request.seed)}};
  std::mt19937_64 rng(request.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (std::size_t i = 0; i < t_s.size(); ++i) {
    const double time_ms = i * request.dt_ms;
    const double pitch_noise = request.noise_mrad * gauss(rng);
    const double yaw_noise = request.noise_mrad * gauss(rng);
    record.pitch.time_ms.push_back(time_ms);
    record.pitch.value_mrad.push_back(nose[i].pitch_rad * 1e3 + pitch_noise);
    record.pitch.line.push_back(0);
    record.yaw.time_ms.push_back(time_ms);
    record.yaw.value_mrad.push_back(nose[i].yaw_rad * 1e3 + yaw_noise);
    record.yaw.line.push_back(0);
  }
  return record;
}

}  // namespace lever
