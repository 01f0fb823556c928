// Fits a record (default: the shipped GEM 8 one) through the installed C++ package and prints
// its mallaunch rate; the rocket is the record's `# rocket:` line. Build: examples/cpp/CMakeLists.txt.
#include <cstdio>

#include "lever/error_status.hpp"
#include "lever/report/flight.hpp"

int main(int argc, char** argv) try {
  const char* csv = argc > 1 ? argv[1] : "datasets/gem8/lever.csv";
  const lever::FlightInput in = lever::read_flight(csv, "", lever::ReadOptions{});
  const lever::Report report = lever::fit_flight(in.record, in.rocket, in.rocket_source, lever::FlightOptions{});
  const lever::Mallaunch& m = report.mallaunch();
  std::printf("%s: mallaunch |omega'| = %.1f +- %.1f mrad/s (goal %.0f mrad/s: P(exceeds) = %.3f)\n", csv,
              m.magnitude_mrad_s, m.sigma_mrad_s, m.goal.goal_mrad_s, m.goal.p_exceeds);
  return 0;
} catch (...) {  // the one-line message and exit status lever-fit gives (docs/architecture.md)
  const lever::ErrorExit e = lever::classify_current_exception();
  std::fprintf(stderr, "fit_gem8: %s\n", e.message.c_str());
  return e.status;
}
