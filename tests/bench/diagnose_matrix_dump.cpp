// Prints every flight of the diagnose acceptance matrix (tests/test_discrepancy.cpp, the same
// flights, copied) with the effects named and the final fit's parameters and sigmas, one line
// per parameter, so that two builds' results can be compared (tools/compare-diagnose.py).
// Not a benchmark: run as build/diagnose_matrix_dump > results.txt.
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "lever/estimation/discrepancy.hpp"
#include "lever/sim/simulate.hpp"

using namespace lever;

#include "../support/diagnose_matrix.hpp"

namespace {
void dump(const std::string& id, const Rocket& rocket, const FitSamples& samples) {
  const DiagnoseResult res = diagnose(rocket, samples);
  std::string found;
  for (const std::string& e : res.effects_found) found += e + ",";
  if (found.empty()) found = "none";
  std::printf("flight %s found %s\n", id.c_str(), found.c_str());
  for (std::size_t s = 0; s < res.steps.size(); ++s) {
    const ExtendedFit& f = res.steps[s].fit;
    std::printf("  step %zu rss %.12e p %.12e\n", s, f.rss, res.steps[s].p_value);
    for (std::size_t i = 0; i < f.params.size(); ++i)
      std::printf("  param %zu %s %.12e %.12e\n", s, f.params[i].name.c_str(), f.theta(static_cast<Eigen::Index>(i)),
                  f.sigma(static_cast<Eigen::Index>(i)));
  }
  for (const CandidateTest& c : res.rejected)
    std::printf("  rejected %s rss %.12e p %.12e\n", effect_info(c.effect).name.c_str(), c.rss, c.p_value);
  std::fflush(stdout);
}
}  // namespace

int main() {
  for (const Flight& f : effect_flights())
    dump(f.rocket + "-" + std::to_string(f.seed) + "-" + f.effects[0], rocket_preset(f.rocket), simulate(f));
  for (const char* rocket : {"gem8", "gem7"}) {
    for (std::uint64_t seed : {101, 102, 103, 104}) {
      Flight f;
      f.rocket = rocket;
      f.seed = seed;
      f.dt_ms = seed % 2 == 0 ? 2.0 : 1.5;
      f.jitter = seed >= 103;
      dump(std::string(rocket) + "-" + std::to_string(seed) + "-clean", rocket_preset(rocket), simulate(f));
    }
  }
  const auto two = two_hidden_effect_flights();
  dump("gem8-201-double", rocket_preset("gem8"), simulate(two[0].first));
  dump("gem7-202-double", rocket_preset("gem7"), simulate(two[1].first));
  return 0;
}
