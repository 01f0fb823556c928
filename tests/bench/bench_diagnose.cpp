// Benchmark of the discrepancy workflow (issue 4): `diagnose` on a GEM 8 flight with 150
// samples per channel and all eight candidates, for a clean flight (one selection round) and
// for a flight with a hidden spin drift (two rounds, with the time-varying integrator).
#include <benchmark/benchmark.h>

#include "lever/estimation/discrepancy.hpp"
#include "lever/sim/simulate.hpp"

namespace {
lever::FitSamples flight(double spin_accel) {
  lever::SimRequest req;
  req.rocket = lever::rocket_preset("gem8");
  req.truth << 0.8722e-3, 0.1947e-3, -0.387, 0.1285, 0.685e-3, 3.214e-3;  // seed paper, GEM 8
  req.t_end_ms = 250.0 * 149.0 / 150.0;
  req.dt_ms = 250.0 / 150.0;  // 150 samples per channel
  req.model = lever::SimModel::kNonlinear;
  req.noise_mrad = 0.05;
  req.hidden.spin_accel_rad_s2 = spin_accel;
  return lever::select_samples(lever::simulate_flight(req));
}

void BM_DiagnoseClean(benchmark::State& state) {
  const lever::Rocket rocket = lever::rocket_preset("gem8");
  const lever::FitSamples samples = flight(0.0);
  for (auto _ : state) benchmark::DoNotOptimize(lever::diagnose(rocket, samples));
}
BENCHMARK(BM_DiagnoseClean)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_DiagnoseSpinDrift(benchmark::State& state) {
  const lever::Rocket rocket = lever::rocket_preset("gem8");
  const lever::FitSamples samples = flight(150.0);
  for (auto _ : state) benchmark::DoNotOptimize(lever::diagnose(rocket, samples));
}
BENCHMARK(BM_DiagnoseSpinDrift)->Unit(benchmark::kMillisecond)->Iterations(3);
}  // namespace

BENCHMARK_MAIN();
