// Benchmark of the discrepancy workflow: `diagnose` on a GEM 8 flight by the
// nonlinear simulation with 50, 150 or 250 samples per channel and all the catalog's
// candidates, for a clean flight (one selection round) and for a flight with a hidden spin
// drift (two rounds, every candidate of the second one time-varying).
#include <benchmark/benchmark.h>

#include "lever/estimation/discrepancy.hpp"
#include "lever/sim/simulate.hpp"

namespace {
lever::FitSamples flight(int samples_per_channel, double spin_accel) {
  const double n = samples_per_channel;
  lever::SimRequest req;
  req.rocket = lever::rocket_preset("gem8");
  req.truth << 0.8722e-3, 0.1947e-3, -0.387, 0.1285, 0.685e-3, 3.214e-3;  // seed paper, GEM 8
  req.t_end_ms = 250.0 * (n - 1.0) / n;
  req.dt_ms = 250.0 / n;
  req.model = lever::SimModel::kNonlinear;
  req.noise_mrad = 0.05;
  req.hidden.spin_accel_rad_s2 = spin_accel;
  return lever::select_samples(lever::simulate_flight(req));
}

void BM_DiagnoseClean(benchmark::State& state) {
  const lever::Rocket rocket = lever::rocket_preset("gem8");
  const lever::FitSamples samples = flight(static_cast<int>(state.range(0)), 0.0);
  for (auto _ : state) benchmark::DoNotOptimize(lever::diagnose(rocket, samples));
}
BENCHMARK(BM_DiagnoseClean)->Arg(50)->Arg(150)->Arg(250)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_DiagnoseSpinDrift(benchmark::State& state) {
  const lever::Rocket rocket = lever::rocket_preset("gem8");
  const lever::FitSamples samples = flight(static_cast<int>(state.range(0)), 150.0);
  for (auto _ : state) benchmark::DoNotOptimize(lever::diagnose(rocket, samples));
}
BENCHMARK(BM_DiagnoseSpinDrift)->Arg(50)->Arg(150)->Arg(250)->Unit(benchmark::kMillisecond)->Iterations(3);

// One design-matrix evaluation of the time-varying model (spin drift, 150 samples per channel):
// the unit the workflow repeats. Argument: 0 Taylor with a new spin acceleration every call (a
// new series, as in a grid or a Ceres step), 1 the RK4 reference, 2 Taylor at the same values
// every call (the series kept, read off again: a clock or instrument parameter changing).
void BM_TimeVaryingDesign(benchmark::State& state) {
  const lever::FitSamples samples = flight(150, 150.0);
  lever::ExtendedModel model(lever::rocket_preset("gem8"), {lever::Effect::kSpinRateDrift});
  model.set_integrator(state.range(0) == 1 ? lever::TimeVaryingIntegrator::kRk4Reference
                                           : lever::TimeVaryingIntegrator::kTaylor);
  Eigen::VectorXd nl(1);
  nl << 150.0;
  Eigen::MatrixXd pitch, yaw;
  for (auto _ : state) {
    if (state.range(0) == 0) nl(0) += 1e-9;
    model.design(nl, samples.pitch.t_s, samples.yaw.t_s, pitch, yaw);
    benchmark::DoNotOptimize(pitch.data());
  }
}
BENCHMARK(BM_TimeVaryingDesign)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);
}  // namespace

BENCHMARK_MAIN();
