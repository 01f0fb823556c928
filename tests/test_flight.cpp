// Tests of the typed core (report/flight, model/rocket's fingerprint, estimation/mallaunch,
// app/exit_status): fit_flight gives the same report as composing the steps by hand, the
// mallaunch physics is computed once and equals its formula, a changed rocket field changes
// the fingerprint and is never served a stale rate map, and each error maps to one status.
#include <catch2/catch.hpp>

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Dense>

#include "lever/app/exit_status.hpp"
#include "lever/errors.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_fingerprint.hpp"
#include "lever/estimation/tolerance.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/report.hpp"

using namespace lever;

namespace {

std::string lever_csv() { return std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv"; }

/// The steps fit_flight stands for, composed by hand as run_fit did before it existed.
Report composed_by_hand(const LeverRecord& record, const Rocket& rocket, Method method, const FitOptions& options,
                        std::optional<double> t_max_ms) {
  const TwoBodyModel model(rocket);
  const FitSamples samples = select_samples(record, t_max_ms);
  GraphicalOptions g;
  g.fixed = options.fixed;
  std::optional<FitResult> lsq;
  std::optional<GraphicalResult> gr;
  if (method != Method::kGraphical) lsq = fit(model, samples, options);
  if (method != Method::kLeastSquares) gr = graphical(model, samples, g);
  ReportContext ctx;
  ctx.input_path = record.source;
  ctx.flight = record.flight;
  ctx.rocket_source = "gem8";
  ctx.t_eog_ms = record.t_eog_ms;
  ctx.t_max_ms = t_max_ms;
  ctx.dropped_before_eog = record.dropped_before_eog;
  ctx.unknown_metadata = record.unknown_keys;
  ctx.method = method;
  ctx.loss = options.loss;
  ctx.fixed = options.fixed;
  ctx.pitch_noise_mrad = options.pitch_noise_mrad;
  ctx.yaw_noise_mrad = options.yaw_noise_mrad;
  Report r = make_report(ctx, model, samples, lsq, gr);
  // The rocket's tolerances (none for the preset: sigma(rocket) 0), least squares only.
  if (r.least_squares) {
    r.rocket_uncertainty =
        propagate_tolerances(*r.model, r.samples, options, *r.least_squares, *r.least_squares_mallaunch);
  }
  return r;
}

/// The misalignment's mean-rate map by a second formulation: the closed-form slope
/// cov(t, h) / var(t) of the straight line through each alpha influence function.
Eigen::Matrix2d slope_map(const TwoBodyModel& model, double span_s) {
  const int n = 401;
  std::vector<double> t(n);
  for (int i = 0; i < n; ++i) t[static_cast<std::size_t>(i)] = span_s * i / (n - 1);
  Eigen::MatrixXd hp(n, kNumParams), hy(n, kNumParams);
  model.influence(t, hp, hy);
  const Eigen::Map<const Eigen::VectorXd> tv(t.data(), n);
  const Eigen::VectorXd tc = tv.array() - tv.mean();
  Eigen::Matrix2d map;
  for (int a = 0; a < 2; ++a) {
    map(0, a) = tc.dot(hp.col(kAlphaY + a)) / tc.squaredNorm();
    map(1, a) = tc.dot(hy.col(kAlphaY + a)) / tc.squaredNorm();
  }
  return map;
}

/// Every number of a Rocket, by name (the fingerprint's compile-time guard covers new ones).
struct NumericField {
  const char* name;
  double* (*get)(Rocket&);
};
const std::vector<NumericField>& numeric_fields() {
  static const std::vector<NumericField> f = {
      {"body1.mass_kg", [](Rocket& r) { return &r.body1.mass_kg; }},
      {"body1.axial_inertia_kg_m2", [](Rocket& r) { return &r.body1.axial_inertia_kg_m2; }},
      {"body1.transverse_inertia_kg_m2", [](Rocket& r) { return &r.body1.transverse_inertia_kg_m2; }},
      {"body1.r_m", [](Rocket& r) { return &r.body1.r_m; }},
      {"body1.l_m", [](Rocket& r) { return &r.body1.l_m; }},
      {"body1.radius_m", [](Rocket& r) { return &r.body1.radius_m; }},
      {"body2.mass_kg", [](Rocket& r) { return &r.body2.mass_kg; }},
      {"body2.axial_inertia_kg_m2", [](Rocket& r) { return &r.body2.axial_inertia_kg_m2; }},
      {"body2.transverse_inertia_kg_m2", [](Rocket& r) { return &r.body2.transverse_inertia_kg_m2; }},
      {"body2.r_m", [](Rocket& r) { return &r.body2.r_m; }},
      {"body2.l_m", [](Rocket& r) { return &r.body2.l_m; }},
      {"body2.radius_m", [](Rocket& r) { return &r.body2.radius_m; }},
      {"stiffness_N_m_per_rad", [](Rocket& r) { return &r.stiffness_N_m_per_rad; }},
      {"damping_N_m_s_per_rad", [](Rocket& r) { return &r.damping_N_m_s_per_rad; }},
      {"thrust_N", [](Rocket& r) { return &r.thrust_N; }},
      {"spin_rate_rad_s", [](Rocket& r) { return &r.spin_rate_rad_s; }},
  };
  return f;
}

}  // namespace

TEST_CASE("fit_flight gives the report of the steps composed by hand, for every method", "[flight]") {
  const LeverRecord record = read_lever_csv(lever_csv());
  const Rocket rocket = rocket_preset("gem8");
  for (const Method method : {Method::kLeastSquares, Method::kGraphical, Method::kBoth}) {
    FlightOptions o;
    o.method = method;
    o.fit.fixed[kAlphaY] = 0.0;
    o.t_max_ms = 150.0;
    const Report a = fit_flight(record, rocket, "gem8", o);
    const Report b = composed_by_hand(record, rocket, method, o.fit, o.t_max_ms);
    INFO(to_string(method));
    CHECK(to_json(a).dump(2) == to_json(b).dump(2));
    CHECK(format_table(a) == format_table(b));
    CHECK(residuals_csv(a) == residuals_csv(b));
  }
}

TEST_CASE("fit_flight_file reads the record and its # rocket: line once and fits it", "[flight]") {
  FlightOptions o;
  const Report from_file = fit_flight_file(lever_csv(), "", o);
  const FlightInput in = read_flight(lever_csv(), "", o.read);
  CHECK(rocket_fingerprint(in.rocket) == rocket_fingerprint(rocket_preset("gem8")));
  CHECK(from_file.context.rocket_source == in.rocket_source);
  CHECK(to_json(from_file).dump() == to_json(fit_flight(in.record, in.rocket, in.rocket_source, o)).dump());
  CHECK(from_file.context.input_path == lever_csv());
}

TEST_CASE("the report carries the mallaunch of each estimate: H_perp / I_T of its EOG state", "[flight]") {
  FlightOptions o;
  o.method = Method::kBoth;
  const Report r = fit_flight_file(lever_csv(), "", o);
  REQUIRE(r.least_squares_mallaunch);
  REQUIRE(r.graphical_mallaunch);
  for (const auto& [m, est] : {std::pair{*r.least_squares_mallaunch, r.least_squares->value},
                               std::pair{*r.graphical_mallaunch, r.graphical->value}}) {
    // The momentum of the Eq. (6) state (two_body.hpp), built here from eog_state.
    const EogState e = eog_state(r.model->rocket(), est);
    CHECK(m.magnitude_mrad_s == Approx(transverse_momentum_rate(r.model->rocket(), e.x0).norm()).epsilon(1e-12));
    // The misalignment's mean drift A alpha, with A from the slope formula.
    const Eigen::Vector2d drift = slope_map(*r.model, 0.2) * Eigen::Vector2d(est(kAlphaY), est(kAlphaZ));
    CHECK(m.misalignment_mrad_s == Approx(drift.norm()).epsilon(1e-9));
  }
  // The primary one (least squares) is what the JSON and the goal warning show.
  const auto j = to_json(r);
  CHECK(j["mallaunch"]["rate_mrad_s"]["value"].get<double>() == r.least_squares_mallaunch->magnitude_mrad_s);
  CHECK(j["graphical"]["mallaunch"]["rate_mrad_s"]["value"].get<double>() == r.graphical_mallaunch->magnitude_mrad_s);
  CHECK(j["mallaunch"]["goal"]["mrad_s"].get<double>() == 10.0);  // the paper's goal
  CHECK(j["mallaunch"]["goal"]["decision"] == "exceeds");
  CHECK(j["mallaunch"]["goal"]["p_exceeds"].get<double>() == r.least_squares_mallaunch->goal.p_exceeds);
}

TEST_CASE("rocket_fingerprint: a changed field of the rocket changes the identity", "[flight][rocket]") {
  const Rocket gem8 = rocket_preset("gem8");
  const std::uint64_t base = rocket_fingerprint(gem8);
  CHECK(rocket_fingerprint(Rocket(gem8)) == base);
  CHECK(rocket_fingerprint(rocket_preset("gem7")) != base);
  // Stable across runs and builds (batch's --resume compares it with an earlier run's value):
  // FNV-1a of a fixed byte sequence does not depend on the process.
  std::uint64_t other_thread = 0;
  std::thread([&] { other_thread = rocket_fingerprint(rocket_preset("gem8")); }).join();
  CHECK(other_thread == base);
  Rocket renamed = gem8;
  renamed.name += "x";
  CHECK(rocket_fingerprint(renamed) != base);
  for (const NumericField& f : numeric_fields()) {
    Rocket r = gem8;
    *f.get(r) = std::nextafter(*f.get(r), 1e300);  // the smallest possible change
    INFO(f.name);
    CHECK(rocket_fingerprint(r) != base);
  }
}

TEST_CASE("a changed rocket field is never served a stale rate map or mallaunch", "[flight][rocket]") {
  const LeverRecord record = read_lever_csv(lever_csv());
  const Rocket gem8 = rocket_preset("gem8");
  const Report base = fit_flight(record, gem8, "gem8", FlightOptions{});  // remembers gem8's map
  int changed = 0;
  for (const NumericField& f : numeric_fields()) {
    Rocket r = gem8;
    *f.get(r) *= 1.05;
    const TwoBodyModel model(r);
    INFO(f.name);
    const Eigen::Matrix2d expected = slope_map(model, 0.2);
    CHECK((misalignment_rate_map(model) - expected).norm() <= 1e-9 * expected.norm());
    const Report rep = fit_flight(record, r, "changed", FlightOptions{});
    const Eigen::Vector2d alpha(rep.value()(kAlphaY), rep.value()(kAlphaZ));
    CHECK(rep.mallaunch().misalignment_mrad_s == Approx((expected * alpha).norm()).epsilon(1e-9));
    if ((expected - slope_map(*base.model, 0.2)).norm() > 1e-6 * expected.norm()) ++changed;
  }
  // Most fields do move the map (otherwise this test could not see a stale one).
  CHECK(changed >= 10);
}

TEST_CASE("fit_flight: bad options and data raise the library's typed errors", "[flight]") {
  const LeverRecord record = read_lever_csv(lever_csv());
  const Rocket gem8 = rocket_preset("gem8");
  FlightOptions o;
  o.t_max_ms = -1.0;
  CHECK_THROWS_AS(fit_flight(record, gem8, "gem8", o), ModelError);
  o.t_max_ms = 0.5;  // a window with fewer samples than parameters: a bad input file
  try {
    (void)fit_flight(record, gem8, "gem8", o);
    FAIL("no error");
  } catch (const InputError& e) {
    CHECK(e.file() == lever_csv());
    CHECK(std::string(e.what()).find("t - t_eog <= 0.5 ms") != std::string::npos);
    CHECK(std::string(e.what()).find("--t-max-ms") == std::string::npos);  // speaks of data, not flags
  }
  o = FlightOptions{};
  o.method = Method::kGraphical;
  o.fit.loss = parse_loss("huber:0.3");
  CHECK_THROWS_AS(fit_flight(record, gem8, "gem8", o), ModelError);
  Rocket still = gem8;
  still.spin_rate_rad_s = 0.0;  // the closed form is for spinning rockets
  try {
    (void)fit_flight(record, still, "still.toml", FlightOptions{});
    FAIL("no error");
  } catch (const InputError& e) {
    CHECK(e.file() == "still.toml");
  }
}

TEST_CASE("exit statuses: one map from error kinds to statuses at the application edge", "[flight][exit]") {
  const auto status_of = [](auto&& thrower) {
    try {
      thrower();
    } catch (...) {
      return classify_current_exception("ctx");
    }
    return ErrorExit{-1, ""};
  };
  CHECK(status_of([] { throw UsageError("--x: bad"); }).status == kExitUsage);
  CHECK(status_of([] { throw ModelError("no spin"); }).status == kExitUsage);
  CHECK(status_of([] { throw InputError("a.csv", 3, 4, "bad cell"); }).status == kExitInput);
  CHECK(status_of([] { throw InputError("a.csv", 3, 4, "bad cell"); }).message == "a.csv:3:4: bad cell");
  CHECK(status_of([] { throw FitError("a.csv: fit failed: x"); }).status == kExitFit);
  const ErrorExit internal = status_of([] { throw std::logic_error("oops"); });
  CHECK(internal.status == kExitInternal);
  CHECK(internal.message == "ctx: internal error: oops");
  CHECK(status_of([] { throw 42; }).status == kExitInternal);
  std::ostringstream err;
  try {
    throw InputError("a.csv", 0, 0, "two\nlines");
  } catch (...) {
    CHECK(report_current_exception(err) == kExitInput);
  }
  CHECK(err.str() == "lever-fit: a.csv: two; lines\n");
}
