// Benchmarks of batch refits (docs/performance.md): single-fit latency against samples per
// flight, the single-flight pipeline of `lever-fit FILE --json`, batch throughput against
// --jobs, and the closed-form fit against the same fit with the model integrated numerically
// (RK45, Boost.Odeint runge_kutta_dopri5) inside the residual, the way a general tool does it.
//
//   bench_batch                                  run the benchmarks
//   bench_batch --make-archive DIR N [SAMPLES]   write N simulated GEM 8 flights under DIR
//                                                (for tools/batch-throughput.sh)
#include <benchmark/benchmark.h>

#include <array>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <ceres/ceres.h>
#include <fmt/format.h>

#include "lever/batch/batch.hpp"
#include "lever/app/cli_fit.hpp"
#include "lever/model/detail/odeint.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/report/report.hpp"
#include "lever/model/rocket.hpp"
#include "lever/sim/simulate.hpp"
#include "lever/model/two_body.hpp"

namespace fs = std::filesystem;

namespace {

const lever::TwoBodyModel& gem8() {
  static const lever::TwoBodyModel model(lever::rocket_preset("gem8"));
  return model;
}

/// A simulated GEM 8 flight over 200 ms with `samples` samples (both channels at each instant).
lever::LeverRecord flight(int i, int samples) {
  lever::SimRequest req;
  req.rocket = lever::rocket_preset("gem8");
  req.rocket_ref = "gem8";
  req.flight = fmt::format("bench-{:06}", i);
  std::mt19937_64 rng(static_cast<std::uint64_t>(i) + 777u);
  std::normal_distribution<double> angle(0.0, 1e-3), rate(0.0, 0.25);
  req.truth << angle(rng), angle(rng), rate(rng), rate(rng), angle(rng), angle(rng);
  const int instants = std::max(2, (samples + 1) / 2);
  req.t_end_ms = 200.0;
  req.dt_ms = 200.0 / (instants - 1);
  req.noise_mrad = 0.05;
  req.seed = static_cast<std::uint64_t>(i) + 1u;
  lever::LeverRecord r = lever::simulate_flight(req);
  if (samples % 2 == 1 && !r.yaw.time_ms.empty()) {  // an odd count: one yaw sample fewer
    r.yaw.time_ms.pop_back();
    r.yaw.value_mrad.pop_back();
    r.yaw.line.pop_back();
  }
  return r;
}

void make_archive(const fs::path& dir, int n, int samples) {
  for (int i = 0; i < n; ++i) {
    const fs::path p = dir / fmt::format("{:03}", i / 1000) / fmt::format("flight-{:06}.csv", i);
    fs::create_directories(p.parent_path());
    std::ofstream out(p, std::ios::binary);
    lever::write_lever_csv(out, flight(i, samples));
  }
}

const fs::path& archive1000() {
  static const fs::path dir = [] {
    const fs::path d = fs::path(LEVER_BINARY_DIR) / "bench-scratch" / "archive-1000";
    if (!fs::exists(d / "done")) {
      fs::remove_all(d);
      make_archive(d, 1000, 50);
      std::ofstream(d / "done") << "1000 flights, 50 samples\n";
    }
    return d;
  }();
  return dir;
}

// --- Single fit latency ---------------------------------------------------------------------

void BM_FitLatency(benchmark::State& state) {
  const lever::FitSamples s = lever::select_samples(flight(1, static_cast<int>(state.range(0))));
  for (auto _ : state) benchmark::DoNotOptimize(lever::fit(gem8(), s));
  state.counters["samples"] = static_cast<double>(s.size());
}
BENCHMARK(BM_FitLatency)->Arg(25)->Arg(50)->Arg(100)->Arg(250)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);

void BM_SingleFlightJson(benchmark::State& state) {
  // What the batch does per flight: `lever-fit FILE --json` in-process (read, rocket, model,
  // fit, report, JSON text).
  const fs::path file = fs::path(LEVER_BINARY_DIR) / "bench-scratch" / "one-flight.csv";
  fs::create_directories(file.parent_path());
  {
    std::ofstream out(file, std::ios::binary);
    lever::write_lever_csv(out, flight(2, 50));
  }
  lever::FitCommand cmd;
  cmd.data_path = file.string();
  cmd.json = true;
  for (auto _ : state) {
    std::ostringstream out, err;
    benchmark::DoNotOptimize(lever::run_fit(cmd, out, err));
  }
}
BENCHMARK(BM_SingleFlightJson)->Unit(benchmark::kMicrosecond);

void BM_MisalignmentRateMap(benchmark::State& state) {
  // A pure function of the rocket that the report evaluates for every flight (mallaunch()).
  for (auto _ : state) benchmark::DoNotOptimize(lever::misalignment_rate_map(gem8()));
}
BENCHMARK(BM_MisalignmentRateMap)->Unit(benchmark::kMicrosecond);

void BM_ModelConstruction(benchmark::State& state) {
  const lever::Rocket r = lever::rocket_preset("gem8");
  for (auto _ : state) benchmark::DoNotOptimize(lever::TwoBodyModel(r));
}
BENCHMARK(BM_ModelConstruction)->Unit(benchmark::kMicrosecond);

// --- Batch throughput -------------------------------------------------------------------------

void BM_BatchThroughput(benchmark::State& state) {
  const fs::path& archive = archive1000();
  lever::BatchOptions o;
  o.inputs = {archive.string()};
  o.outdir = fs::path(LEVER_BINARY_DIR) / "bench-scratch" / fmt::format("out-jobs{}", state.range(0));
  o.jobs = static_cast<int>(state.range(0));
  o.progress = lever::ProgressMode::kNone;
  o.handle_signals = false;
  std::size_t flights = 0;
  for (auto _ : state) {
    std::ostringstream err;
    flights += lever::run_batch(o, err).fitted;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(flights));
  state.counters["flights_per_s"] = benchmark::Counter(static_cast<double>(flights), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_BatchThroughput)->Arg(1)->Arg(2)->Iterations(3)->UseRealTime()->Unit(benchmark::kMillisecond);

// --- Closed form against RK45 inside the residual ---------------------------------------------
//
// The same least-squares problem both ways: six parameters in display units, one residual per
// sample (model - data), Jacobian by forward differences, DENSE_QR, same start and tolerances.
// Only the model evaluation differs: the closed-form solution of Eqs. (1), (4), (5)
// (TwoBodyModel::nose_angles) or the integration of the same equations with an adaptive
// Dormand-Prince 5(4) stepper (dense output, abs 1e-12 rad, rel 1e-10) through the sample times.

struct Data {
  std::vector<double> t_s;                   // instants (both channels sampled at each)
  std::vector<double> pitch_mrad, yaw_mrad;
};

Data data_of(int samples) {
  const lever::LeverRecord r = flight(3, samples % 2 == 0 ? samples : samples + 1);
  Data d;
  for (std::size_t i = 0; i < r.pitch.time_ms.size(); ++i) {
    d.t_s.push_back(r.pitch.time_ms[i] / 1000.0);
    d.pitch_mrad.push_back(r.pitch.value_mrad[i]);
    d.yaw_mrad.push_back(r.yaw.value_mrad[i]);
  }
  return d;
}

lever::Params si_of(double const* p) {
  lever::Params x;
  for (int j = 0; j < lever::kNumParams; ++j) x(j) = p[j] / 1000.0;
  return x;
}

struct ClosedFormResidual {
  const lever::TwoBodyModel* model;
  const Data* d;
  bool operator()(double const* const* p, double* r) const {
    const lever::Params x = si_of(p[0]);
    const std::size_t n = d->t_s.size();
    for (std::size_t i = 0; i < n; ++i) {
      const lever::NoseAngles a = model->nose_angles(x, d->t_s[i]);
      r[i] = a.pitch_rad * 1000.0 - d->pitch_mrad[i];
      r[n + i] = a.yaw_rad * 1000.0 - d->yaw_mrad[i];
    }
    return true;
  }
};

using State8 = std::array<double, 8>;  // x (6), Theta, Psi

/// Nose angles (rad) at the instants by integrating Eq. (1) and Eq. (4) with dopri5.
void integrate_nose(const lever::TwoBodyModel& model, const lever::Params& x, const std::vector<double>& t_s,
                    std::vector<double>& pitch, std::vector<double>& yaw) {
  namespace odeint = boost::numeric::odeint;
  const lever::LinearMatrices& m = model.matrices();
  const lever::Matrix6 I_inv = m.I.inverse();
  const lever::Matrix6 A = I_inv * m.B;
  const lever::Vector6 f = I_inv * (m.T_alpha * Eigen::Vector2d(x(lever::kAlphaY), x(lever::kAlphaZ)));
  const double spin = model.rocket().spin_rate_rad_s;
  const lever::EogState e = lever::eog_state(model.rocket(), x);
  State8 y{};
  for (int k = 0; k < 6; ++k) y[static_cast<std::size_t>(k)] = e.x0(k);
  y[6] = e.Theta0_rad;
  y[7] = e.Psi0_rad;
  const auto rhs = [&](const State8& s, State8& ds, double t) {
    for (int r = 0; r < 6; ++r) {
      double v = f(r);
      for (int c = 0; c < 6; ++c) v += A(r, c) * s[static_cast<std::size_t>(c)];
      ds[static_cast<std::size_t>(r)] = v;
    }
    const std::complex<double> w = std::polar(1.0, spin * t) * std::complex<double>(s[0], s[1]);
    ds[6] = w.real();
    ds[7] = w.imag();
  };
  std::vector<double> times;
  times.reserve(t_s.size() + 1);
  const bool prepend = t_s.empty() || t_s.front() > 0.0;
  if (prepend) times.push_back(0.0);
  times.insert(times.end(), t_s.begin(), t_s.end());
  pitch.resize(t_s.size());
  yaw.resize(t_s.size());
  std::size_t k = 0;
  const std::size_t offset = prepend ? 1 : 0;
  const auto observe = [&](const State8& s, double t) {
    if (k++ < offset) return;
    const std::size_t i = k - 1 - offset;
    const std::complex<double> n =
        std::complex<double>(s[6], s[7]) + std::polar(1.0, spin * t) * std::complex<double>(s[4], s[5]);
    pitch[i] = n.real();
    yaw[i] = n.imag();
  };
  auto stepper = odeint::make_dense_output(1e-12, 1e-10, odeint::runge_kutta_dopri5<State8>());
  odeint::integrate_times(stepper, rhs, y, times.begin(), times.end(), 1e-5, observe);
}

struct Rk45Residual {
  const lever::TwoBodyModel* model;
  const Data* d;
  bool operator()(double const* const* p, double* r) const {
    std::vector<double> pitch, yaw;
    integrate_nose(*model, si_of(p[0]), d->t_s, pitch, yaw);
    const std::size_t n = d->t_s.size();
    for (std::size_t i = 0; i < n; ++i) {
      r[i] = pitch[i] * 1000.0 - d->pitch_mrad[i];
      r[n + i] = yaw[i] * 1000.0 - d->yaw_mrad[i];
    }
    return true;
  }
};

template <typename Residual>
ceres::Solver::Summary solve(const Data& d, std::array<double, 6>& p) {
  p.fill(0.0);
  auto* cost = new ceres::DynamicNumericDiffCostFunction<Residual, ceres::FORWARD>(new Residual{&gem8(), &d});
  cost->AddParameterBlock(6);
  cost->SetNumResiduals(static_cast<int>(2 * d.t_s.size()));
  ceres::Problem problem;
  problem.AddResidualBlock(cost, nullptr, p.data());
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::DENSE_QR;
  o.max_num_iterations = 50;
  o.num_threads = 1;
  o.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(o, &problem, &summary);
  return summary;
}

template <typename Residual>
double seconds_per_fit(const Data& d, int repeats) {
  std::array<double, 6> p{};
  const auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < repeats; ++k) benchmark::DoNotOptimize(solve<Residual>(d, p));
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / repeats;
}

template <typename Residual>
void fit_with(benchmark::State& state) {
  const Data d = data_of(static_cast<int>(state.range(0)));
  std::array<double, 6> p{};
  ceres::Solver::Summary summary;
  const auto t0 = std::chrono::steady_clock::now();
  std::int64_t fits = 0;
  for (auto _ : state) {
    summary = solve<Residual>(d, p);
    ++fits;
  }
  const double per_fit = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / fits;
  state.counters["iterations"] = static_cast<double>(summary.iterations.size());
  state.counters["final_cost"] = summary.final_cost;
  state.counters["dTheta_n0_mrad_s"] = p[2];
  // The measured ratios: this fit's time over the closed-form residual fit and over the
  // production fit (lever::fit: influence functions computed once, analytic Jacobian, noise
  // estimation, covariance and whiteness test included) on the same data.
  state.counters["x_closed_form_residual"] = per_fit / seconds_per_fit<ClosedFormResidual>(d, 20);
  const lever::FitSamples s = lever::make_samples(
      [&] {
        std::vector<double> t;
        for (double x : d.t_s) t.push_back(1000.0 * x);
        return t;
      }(),
      d.pitch_mrad,
      [&] {
        std::vector<double> t;
        for (double x : d.t_s) t.push_back(1000.0 * x);
        return t;
      }(),
      d.yaw_mrad);
  const auto t1 = std::chrono::steady_clock::now();
  constexpr int kProd = 50;
  for (int k = 0; k < kProd; ++k) benchmark::DoNotOptimize(lever::fit(gem8(), s));
  const double prod = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count() / kProd;
  state.counters["x_production_fit"] = per_fit / prod;
}

void BM_FitClosedFormResidual(benchmark::State& state) { fit_with<ClosedFormResidual>(state); }
void BM_FitRk45Residual(benchmark::State& state) { fit_with<Rk45Residual>(state); }
BENCHMARK(BM_FitClosedFormResidual)->Arg(50)->Arg(250)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_FitRk45Residual)->Arg(50)->Arg(250)->Unit(benchmark::kMicrosecond);

void BM_ModelAgreement(benchmark::State& state) {
  // Not a timing: RK45 and the closed form agree (max |difference| over the samples, mrad).
  const Data d = data_of(250);
  lever::Params x;
  x << 0.9e-3, 0.2e-3, -0.39, 0.13, 0.7e-3, 3.2e-3;
  std::vector<double> pitch, yaw;
  for (auto _ : state) integrate_nose(gem8(), x, d.t_s, pitch, yaw);
  double worst = 0.0;
  for (std::size_t i = 0; i < d.t_s.size(); ++i) {
    const lever::NoseAngles a = gem8().nose_angles(x, d.t_s[i]);
    worst = std::max({worst, std::abs(a.pitch_rad - pitch[i]), std::abs(a.yaw_rad - yaw[i])});
  }
  state.counters["max_diff_mrad"] = worst * 1000.0;
}
BENCHMARK(BM_ModelAgreement)->Iterations(3)->Unit(benchmark::kMicrosecond);

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 4 && std::string(argv[1]) == "--make-archive") {
    const int n = std::atoi(argv[3]);
    const int samples = argc >= 5 ? std::atoi(argv[4]) : 50;
    if (n <= 0 || samples < 2) {
      std::cerr << "usage: bench_batch --make-archive DIR N [SAMPLES]\n";
      return 2;
    }
    make_archive(argv[2], n, samples);
    return 0;
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
