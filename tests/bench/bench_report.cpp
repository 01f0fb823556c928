// Benchmarks of the report's JSON views (docs/performance.md): the `--json` text, a batch
// results line and the nlohmann tree (Python's as_dict) of the shipped GEM 8 record's report,
// least squares alone and both methods; the fit is done once, outside the timed loop.
//
//   bench_report                                 run the benchmarks
#include <benchmark/benchmark.h>

#include <string>

#include "lever/report/flight.hpp"
#include "lever/report/report.hpp"
#include "lever/report/report_json.hpp"

namespace {

const lever::Report& gem8_report(lever::Method method) {
  static const auto make = [](lever::Method m) {
    lever::FlightOptions o;
    o.method = m;
    return lever::fit_flight_file(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv", "", o);
  };
  static const lever::Report least_squares = make(lever::Method::kLeastSquares);
  static const lever::Report both = make(lever::Method::kBoth);
  return method == lever::Method::kBoth ? both : least_squares;
}

lever::Method method_of(const benchmark::State& state) {
  return state.range(0) == 0 ? lever::Method::kLeastSquares : lever::Method::kBoth;
}

void BM_ReportJsonText(benchmark::State& state) {
  const lever::Report& r = gem8_report(method_of(state));
  for (auto _ : state) benchmark::DoNotOptimize(lever::json_text(r));
}
BENCHMARK(BM_ReportJsonText)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_ReportJsonLine(benchmark::State& state) {
  const lever::Report& r = gem8_report(method_of(state));
  for (auto _ : state) benchmark::DoNotOptimize(lever::json_line(r));
}
BENCHMARK(BM_ReportJsonLine)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_ReportJsonTree(benchmark::State& state) {
  const lever::Report& r = gem8_report(method_of(state));
  for (auto _ : state) benchmark::DoNotOptimize(lever::to_json(r));
}
BENCHMARK(BM_ReportJsonTree)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
