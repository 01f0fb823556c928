// Cost of the modal model against the two-body closed form for the same 200 ms nose history
// (the seed paper: "an order of magnitude greater"). GEM 7, first guidance mode excited with
// 1 mm and the paper's misalignment; samples every 1 ms after EOG (201), as lever-sim writes.
//   ./build/bench_modal --benchmark_min_time=0.5
// The ratio that matters: BM_Modal_Launch_200ms / BM_TwoBody_ClosedForm_200ms (both without
// model construction); the *_WithSetup variants include building the models.
#include <benchmark/benchmark.h>

#include <vector>

#include "lever/model/modal_model.hpp"
#include "lever/model/two_body.hpp"

namespace {

std::vector<double> samples() {
  std::vector<double> t;
  for (int i = 0; i <= 200; ++i) t.push_back(i * 1e-3);
  return t;
}

lever::ModalInputs inputs() {
  lever::ModalInputs in;
  in.mode1_amplitude_m = 1e-3;
  in.alpha_y_rad = 0.677e-3;
  in.alpha_z_rad = 4.5e-3;
  return in;
}

const lever::Beam& beam() {
  static const lever::Beam b = lever::equivalent_beam(lever::rocket_preset("gem7"));
  return b;
}

lever::Params two_body_params() {
  // The modal model's EOG nose angles and rates, so that both compute the same flight.
  const lever::ModalModel m(beam(), lever::rocket_preset("gem7"));
  const lever::ModalSample s = m.simulate(inputs(), std::vector<double>{0.0}).after_eog;
  lever::Params p;
  p << s.pitch_rad, s.yaw_rad, s.pitch_rate_rad_s, s.yaw_rate_rad_s, inputs().alpha_y_rad, inputs().alpha_z_rad;
  return p;
}

void BM_TwoBody_ClosedForm_200ms(benchmark::State& state) {
  const lever::TwoBodyModel model(lever::rocket_preset("gem7"));
  const lever::Params p = two_body_params();
  const std::vector<double> t = samples();
  for (auto _ : state) {
    double sum = 0.0;
    for (double ti : t) sum += model.nose_angles(p, ti).pitch_rad;
    benchmark::DoNotOptimize(sum);
  }
}
BENCHMARK(BM_TwoBody_ClosedForm_200ms)->Unit(benchmark::kMicrosecond);

void BM_TwoBody_ClosedForm_200ms_WithSetup(benchmark::State& state) {
  const lever::Rocket rocket = lever::rocket_preset("gem7");
  const lever::Params p = two_body_params();
  const std::vector<double> t = samples();
  for (auto _ : state) {
    const lever::TwoBodyModel model(rocket);
    double sum = 0.0;
    for (double ti : t) sum += model.nose_angles(p, ti).pitch_rad;
    benchmark::DoNotOptimize(sum);
  }
}
BENCHMARK(BM_TwoBody_ClosedForm_200ms_WithSetup)->Unit(benchmark::kMicrosecond);

void BM_Modal_Launch_200ms(benchmark::State& state) {
  // Guidance (69.7 ms), transformation at EOG, free flight to 200 ms.
  const lever::ModalModel model(beam(), lever::rocket_preset("gem7"));
  const lever::ModalInputs in = inputs();
  const std::vector<double> t = samples();
  for (auto _ : state) benchmark::DoNotOptimize(model.simulate(in, t).samples.back().pitch_rad);
}
BENCHMARK(BM_Modal_Launch_200ms)->Unit(benchmark::kMicrosecond);

void BM_Modal_Launch_200ms_RelTol1e6(benchmark::State& state) {
  // A looser error control (nose angles still within 3e-7 mrad of a 1e-13 reference).
  const lever::ModalModel model(beam(), lever::rocket_preset("gem7"));
  lever::ModalInputs in = inputs();
  in.rel_tol = 1e-6;
  in.abs_tol = 1e-12;
  const std::vector<double> t = samples();
  for (auto _ : state) benchmark::DoNotOptimize(model.simulate(in, t).samples.back().pitch_rad);
}
BENCHMARK(BM_Modal_Launch_200ms_RelTol1e6)->Unit(benchmark::kMicrosecond);

void BM_Modal_FreeFlightOnly_200ms(benchmark::State& state) {
  const lever::ModalModel model(beam(), lever::rocket_preset("gem7"));
  const lever::ModalInputs in = inputs();
  const lever::ModalState eog = model.simulate(in, std::vector<double>{0.0}).after_eog.state;
  const std::vector<double> t = samples();
  for (auto _ : state) benchmark::DoNotOptimize(model.propagate(eog, in, t).back().pitch_rad);
}
BENCHMARK(BM_Modal_FreeFlightOnly_200ms)->Unit(benchmark::kMicrosecond);

void BM_Modal_Launch_200ms_WithSetup(benchmark::State& state) {
  const lever::Rocket rocket = lever::rocket_preset("gem7");
  const lever::ModalInputs in = inputs();
  const std::vector<double> t = samples();
  for (auto _ : state) {
    const lever::ModalModel model(beam(), rocket);
    benchmark::DoNotOptimize(model.simulate(in, t).samples.back().pitch_rad);
  }
}
BENCHMARK(BM_Modal_Launch_200ms_WithSetup)->Unit(benchmark::kMicrosecond);

void BM_EquivalentBeam(benchmark::State& state) {
  const lever::Rocket rocket = lever::rocket_preset("gem7");
  for (auto _ : state) benchmark::DoNotOptimize(lever::equivalent_beam(rocket).segments.back().EI_N_m2);
}
BENCHMARK(BM_EquivalentBeam)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
