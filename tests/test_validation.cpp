// Tests of the held-out prediction check (module estimation/validation): a correct model
// predicts the held-out samples to their noise plus its propagated parameter uncertainty; an
// unmodelled effect that grows with time (a spin drift in the nonlinear simulation) does not.
#include <catch2/catch.hpp>

#include <cmath>
#include <string>

#include "lever/errors.hpp"
#include "lever/estimation/validation.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/flight.hpp"
#include "lever/sim/simulate.hpp"
#include "support/paper_values.hpp"

using namespace lever;

namespace {

LeverRecord record(SimModel model, std::uint64_t seed, double spin_accel_rad_s2 = 0.0) {
  SimRequest req;
  req.rocket = rocket_preset("gem8");
  req.rocket_ref = "gem8";
  req.truth = test::paper_gem8_lsq();
  req.model = model;
  req.t_end_ms = 200.0;
  req.dt_ms = 1.0;
  req.noise_mrad = 0.05;
  req.seed = seed;
  req.hidden.spin_accel_rad_s2 = spin_accel_rad_s2;
  return simulate_flight(req);
}

Report validated(const LeverRecord& r, double after_ms) {
  FlightOptions o;
  o.validate_after_ms = after_ms;
  return fit_flight(r, rocket_preset("gem8"), "gem8", o);
}

}  // namespace

TEST_CASE("split_samples puts t - t_eog < T before and the rest after, in time order", "[validation]") {
  const FitSamples all = make_samples({0.0, 1.0, 2.0, 3.0}, {1, 2, 3, 4}, {0.5, 2.5}, {5, 6});
  FitSamples before, after;
  split_samples(all, 2.0, before, after);
  CHECK(before.pitch.value_mrad == std::vector<double>{1, 2});
  CHECK(after.pitch.value_mrad == std::vector<double>{3, 4});
  CHECK(before.yaw.value_mrad == std::vector<double>{5});
  CHECK(after.yaw.value_mrad == std::vector<double>{6});
  CHECK(before.size() + after.size() == all.size());
}

TEST_CASE("a correct model predicts the held-out half to the noise plus its propagated uncertainty",
          "[validation]") {
  // Closed-form truth, independent noise: E[rms^2] = E[noise^2 + h' C h] over the held-out
  // samples, so ratio^2 / expected_ratio^2 averages 1 (20 seeds of ~200 held-out samples:
  // each is 1 +- 0.1, the mean 1 +- 0.025).
  double sum = 0.0;
  const int seeds = 20;
  for (int seed = 1; seed <= seeds; ++seed) {
    const Report rep = validated(record(SimModel::kClosedForm, static_cast<std::uint64_t>(seed)), 100.0);
    REQUIRE(rep.validation);
    const Validation& v = *rep.validation;
    CHECK(v.after_ms == 100.0);
    CHECK(v.n == 2 * 101);  // 100..200 ms at 1 ms, both channels
    CHECK(v.noise_mrad == Approx(0.05).epsilon(0.15));
    CHECK(v.expected_ratio >= 1.0);
    CHECK(v.expected_ratio < 1.2);
    CHECK(v.ratio < 1.4);
    CHECK(v.ratio > 0.7);
    sum += (v.ratio * v.ratio) / (v.expected_ratio * v.expected_ratio);
  }
  CHECK(sum / seeds == Approx(1.0).margin(0.1));
}

TEST_CASE("an unmodelled spin drift makes the held-out prediction decisively worse than the noise", "[validation]") {
  // The nonlinear simulation with a spin torque: the bending plane turns faster and faster
  // away from the closed form's, a drift the first half cannot show and the second half does.
  const Report clean = validated(record(SimModel::kNonlinear, 11), 100.0);
  const Report drift = validated(record(SimModel::kNonlinear, 11, 200.0), 100.0);
  REQUIRE(clean.validation);
  REQUIRE(drift.validation);
  INFO("clean ratio " << clean.validation->ratio << ", drift ratio " << drift.validation->ratio);
  // 202 held-out samples: a correct model's ratio / expected is 1 +- 0.05 (chi-square with 202
  // dof), so 1.25 is 5 sigma above it and 1.5 is 10 (measured: clean 1.05 / 1.05, drift 2.40 / 1.05).
  CHECK(clean.validation->ratio < 1.25 * clean.validation->expected_ratio);
  CHECK(drift.validation->ratio > 1.5 * drift.validation->expected_ratio);
}

TEST_CASE("a validation time with no sample on one side, or not positive, is refused", "[validation]") {
  const LeverRecord r = record(SimModel::kClosedForm, 3);
  for (double t : {0.0, -5.0, 1e6}) {
    INFO("after_ms " << t);
    CHECK_THROWS_AS(validated(r, t), ModelError);
  }
  try {
    (void)validated(r, 500.0);
  } catch (const ModelError& e) {
    const std::string m = e.what();
    CHECK(m.find("no sample at or after it") != std::string::npos);
    CHECK(m.find("0 .. 200 ms") != std::string::npos);
  }
}
