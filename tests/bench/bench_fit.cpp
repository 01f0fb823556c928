// Benchmarks of the GEM 8 fit (module fit) and of what it is made of: the influence functions,
// the graphical method, and the candidate ways to get the covariance (ceres::Covariance with
// DENSE_SVD or SPARSE_QR, or Eigen on the final Jacobian), which docs/fitting.md compares.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <ceres/ceres.h>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

namespace {

const lever::TwoBodyModel& gem8() {
  static const lever::TwoBodyModel model(lever::rocket_preset("gem8"));
  return model;
}

const lever::FitSamples& gem8_samples() {
  static const lever::FitSamples s =
      lever::select_samples(lever::read_lever_csv(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv"));
  return s;
}

void BM_FitGem8(benchmark::State& state) {
  // The default fit: noise estimated per channel (first fit + weighted refit), Ceres
  // covariance, whiteness test and coloured-residual correction.
  for (auto _ : state) benchmark::DoNotOptimize(lever::fit(gem8(), gem8_samples()));
}
BENCHMARK(BM_FitGem8)->Unit(benchmark::kMicrosecond);

void BM_FitGem8KnownNoise(benchmark::State& state) {
  lever::FitOptions o;
  o.pitch_noise_mrad = 0.1;
  o.yaw_noise_mrad = 0.1;
  for (auto _ : state) benchmark::DoNotOptimize(lever::fit(gem8(), gem8_samples(), o));
}
BENCHMARK(BM_FitGem8KnownNoise)->Unit(benchmark::kMicrosecond);

void BM_FitGem8Huber(benchmark::State& state) {
  lever::FitOptions o;
  o.loss = lever::parse_loss("huber:0.3");
  for (auto _ : state) benchmark::DoNotOptimize(lever::fit(gem8(), gem8_samples(), o));
}
BENCHMARK(BM_FitGem8Huber)->Unit(benchmark::kMicrosecond);

void BM_GraphicalGem8(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(lever::graphical(gem8(), gem8_samples()));
}
BENCHMARK(BM_GraphicalGem8)->Unit(benchmark::kMicrosecond);

void BM_InfluenceGem8Samples(benchmark::State& state) {
  // What the fit evaluates: 47 samples at 30 distinct instants.
  for (auto _ : state) benchmark::DoNotOptimize(lever::stacked_influence(gem8(), gem8_samples()));
}
BENCHMARK(BM_InfluenceGem8Samples)->Unit(benchmark::kMicrosecond);

void BM_InfluencePerInstant(benchmark::State& state) {
  const auto n = static_cast<Eigen::Index>(state.range(0));
  std::vector<double> t(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) t[static_cast<std::size_t>(i)] = 0.2 * static_cast<double>(i) / static_cast<double>(n);
  Eigen::MatrixXd p(n, lever::kNumParams), y(n, lever::kNumParams);
  for (auto _ : state) {
    gem8().influence(t, p, y);
    benchmark::DoNotOptimize(p.data());
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_InfluencePerInstant)->Arg(30)->Arg(1000)->Unit(benchmark::kMicrosecond);

// --- Covariance alternatives on the whitened GEM 8 problem -------------------------------

class Row final : public ceres::SizedCostFunction<1, 6> {
 public:
  Row(const double* h, double y) : y_(y) {
    for (int j = 0; j < 6; ++j) h_[j] = h[j];
  }
  bool Evaluate(double const* const* x, double* r, double** J) const override {
    double s = -y_;
    for (int j = 0; j < 6; ++j) s += h_[j] * x[0][j];
    r[0] = s;
    if (J != nullptr && J[0] != nullptr) {
      for (int j = 0; j < 6; ++j) J[0][j] = h_[j];
    }
    return true;
  }

 private:
  double h_[6];
  double y_;
};

void covariance_with(benchmark::State& state, ceres::CovarianceAlgorithmType algorithm) {
  const Eigen::MatrixXd H = lever::stacked_influence(gem8(), gem8_samples()) / 0.1;  // whitened
  for (auto _ : state) {
    double x[6] = {0.87, 0.19, -387, 128, 0.7, 3.2};
    ceres::Problem problem;
    for (Eigen::Index i = 0; i < H.rows(); ++i) {
      const Eigen::Matrix<double, 1, 6> h = H.row(i);
      problem.AddResidualBlock(new Row(h.data(), 0.0), nullptr, x);
    }
    ceres::Covariance::Options o;
    o.algorithm_type = algorithm;
    ceres::Covariance cov(o);
    const std::vector<std::pair<const double*, const double*>> blocks = {{x, x}};
    benchmark::DoNotOptimize(cov.Compute(blocks, &problem));
    double c[36];
    cov.GetCovarianceBlock(x, x, c);
    benchmark::DoNotOptimize(c[0]);
  }
}
void BM_CeresCovarianceDenseSvd(benchmark::State& state) { covariance_with(state, ceres::DENSE_SVD); }
void BM_CeresCovarianceSparseQr(benchmark::State& state) { covariance_with(state, ceres::SPARSE_QR); }
BENCHMARK(BM_CeresCovarianceDenseSvd)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_CeresCovarianceSparseQr)->Unit(benchmark::kMicrosecond);

void BM_EigenCovariance(benchmark::State& state) {
  const Eigen::MatrixXd H = lever::stacked_influence(gem8(), gem8_samples()) / 0.1;
  for (auto _ : state) {
    const Eigen::MatrixXd c = (H.transpose() * H).ldlt().solve(Eigen::MatrixXd::Identity(6, 6));
    benchmark::DoNotOptimize(c.data());
  }
}
BENCHMARK(BM_EigenCovariance)->Unit(benchmark::kMicrosecond);


// --- Scaling: a closed-form record of n samples per channel over 250 ms ----------

lever::FitSamples closed_form_record(int n) {
  lever::Params truth;
  truth << 0.8722, 0.1947, -387.0, 128.5, 0.685, 3.214;
  std::vector<double> t_ms(static_cast<std::size_t>(n)), t_s(t_ms.size());
  for (int i = 0; i < n; ++i) {
    t_ms[static_cast<std::size_t>(i)] = 250.0 * i / (n - 1);
    t_s[static_cast<std::size_t>(i)] = t_ms[static_cast<std::size_t>(i)] / 1000.0;
  }
  std::vector<double> p, y;
  lever::model_curves(gem8(), truth, t_s, p, y);
  std::mt19937_64 rng(1);
  std::normal_distribution<double> noise(0.0, 0.1);
  for (double& v : p) v += noise(rng);
  for (double& v : y) v += noise(rng);
  return lever::make_samples(t_ms, p, t_ms, y);
}

void BM_FitSamplesPerChannel(benchmark::State& state) {
  // The default fit (noise estimated) of a long record: the cost must grow like n.
  const lever::FitSamples s = closed_form_record(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(lever::fit(gem8(), s));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_FitSamplesPerChannel)->Arg(1000)->Arg(10000)->Arg(100000)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();

void BM_ParseCsv(benchmark::State& state) {
  // lever-csv parsing of a 100,000-row record as lever-sim writes it (6 decimals).
  const lever::FitSamples s = closed_form_record(100000);
  lever::LeverRecord r;
  r.rocket_ref = "gem8";
  r.pitch.time_ms = s.pitch.time_ms;
  r.pitch.value_mrad = s.pitch.value_mrad;
  r.yaw.time_ms = s.yaw.time_ms;
  r.yaw.value_mrad = s.yaw.value_mrad;
  std::ostringstream out;
  lever::write_lever_csv(out, r);
  const std::string text = out.str();
  for (auto _ : state) benchmark::DoNotOptimize(lever::parse_lever_csv(text, "bench.csv"));
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(text.size()));
}
BENCHMARK(BM_ParseCsv)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
