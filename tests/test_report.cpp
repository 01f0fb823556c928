// Tests of the report (module report) and the figure (module plot): the mallaunch rate and its
// propagated uncertainty, the misalignment's mean-rate map against the rotating-torque
// estimate, the JSON schema, the residual CSV, and the PNG/SVG files.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>
#include <unistd.h>
#include <string>
#include <vector>
#include <thread>

#include <Eigen/Dense>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/report/plot.hpp"
#include "lever/report/report.hpp"
#include "lever/report/report_json.hpp"
#include "lever/model/rocket.hpp"

using namespace lever;

namespace {
const TwoBodyModel& gem8() {
  static const TwoBodyModel model(rocket_preset("gem8"));
  return model;
}
std::string lever_csv() { return std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv"; }

Report gem8_report(Method method) {
  const FitSamples s = select_samples(read_lever_csv(lever_csv()));
  ReportContext ctx;
  ctx.input_path = "lever.csv";
  ctx.flight = "GEM8-lsq-truth";
  ctx.rocket_source = "gem8";
  ctx.method = method;
  std::optional<FitResult> f;
  std::optional<GraphicalResult> g;
  if (method != Method::kGraphical) f = fit(gem8(), s);
  if (method != Method::kLeastSquares) g = graphical(gem8(), s);
  return make_report(ctx, gem8(), s, f, g);
}

std::filesystem::path temp_dir(const std::string& tag) {
  const auto d = std::filesystem::temp_directory_path() / ("lever_report_test_" + tag + "_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d;
}
}  // namespace

TEST_CASE("mallaunch rate: H_perp / I_T of the Eq. (6) state, C_H (dTheta_n0, dPsi_n0) plus the angles' share, and its sigma",
          "[report]") {
  const FitResult f = fit(gem8(), select_samples(read_lever_csv(lever_csv())));
  const Mallaunch m = mallaunch(gem8(), f.value, f.covariance);
  // docs/two-body-model.md (M2), written out from the rocket's numbers.
  const Rocket& rk = gem8().rocket();
  const DerivedQuantities q = derive(rk);
  const double L = rk.body1.l_m + rk.body2.r_m;
  const double C_H = q.k1 * (rk.body2.transverse_inertia_kg_m2 + q.sigma_kg * rk.body2.r_m * L) / q.I_T_kg_m2 - q.k1 / q.k2;
  const double c_angle = rk.spin_rate_rad_s * q.k1 * rk.body2.axial_inertia_kg_m2 / q.I_T_kg_m2;
  CHECK(m.c_factor == Approx(C_H).epsilon(1e-12));
  CHECK(m.c_factor_precession == gem8().c_factor());
  CHECK(m.rate_pitch_mrad_s == Approx(C_H * f.value(kThetaRateN0) + c_angle * f.value(kPsiN0)).epsilon(1e-12));
  CHECK(m.rate_yaw_mrad_s == Approx(C_H * f.value(kPsiRateN0) - c_angle * f.value(kThetaN0)).epsilon(1e-12));
  CHECK(m.magnitude_mrad_s == Approx(std::hypot(m.rate_pitch_mrad_s, m.rate_yaw_mrad_s)));
  // The base model's total is its vibration-induced rate, one source.
  REQUIRE(m.total.sources.size() == 1);
  CHECK(m.total.sources[0].name == "vibration");
  CHECK(m.total.total.magnitude_mrad_s == m.magnitude_mrad_s);
  CHECK(m.total.total.sigma_mrad_s == m.sigma_mrad_s);
  // Seed paper: "an estimated magnitude ... of about 111 mrad/s" from its least-squares rates;
  // C_H (0.2753) gives 112.3 mrad/s for the paper's rates, so the GEM 8 fit lands there.
  CHECK(m.magnitude_mrad_s == Approx(111.0).margin(3.0 * m.sigma_mrad_s));
  // First-order propagation against sampling the estimate's distribution (all six parameters:
  // the nose angles enter too).
  std::mt19937 rng(11);
  std::normal_distribution<double> n01;
  const Eigen::LLT<Matrix6> llt(f.covariance + 1e-18 * Matrix6::Identity());
  double s1 = 0.0, s2 = 0.0;
  const int draws = 20000;
  for (int i = 0; i < draws; ++i) {
    Params z;
    for (int j = 0; j < kNumParams; ++j) z(j) = n01(rng);
    const Params v = f.value + llt.matrixL() * z;
    const double mag = std::hypot(C_H * v(kThetaRateN0) + c_angle * v(kPsiN0), C_H * v(kPsiRateN0) - c_angle * v(kThetaN0));
    s1 += mag;
    s2 += mag * mag;
  }
  const double sd = std::sqrt(s2 / draws - std::pow(s1 / draws, 2));
  CHECK(m.sigma_mrad_s == Approx(sd).epsilon(0.03));
  CHECK(m.goal_mrad_s == 10.0);
}

TEST_CASE("the misalignment's mean rate matches the rotating-torque drift", "[report]") {
  // A body-fixed torque F_T l_C alpha spinning at Omega1 makes the mean axis drift at
  // F_T l_C alpha / (I_T Omega1), perpendicular to alpha; the model's map must agree to a few
  // percent (the rest is the joint's bending and the thrust's sideways part).
  const DerivedQuantities q = derive(gem8().rocket());
  const double drift = gem8().rocket().thrust_N * q.l_C_m / (q.I_T_kg_m2 * gem8().rocket().spin_rate_rad_s);
  const Eigen::Matrix2d A = misalignment_rate_map(gem8());
  INFO("map " << A << " hand formula " << drift);
  // Axisymmetric: a rotation-scaling [[a, b], [-b, a]] of (alpha_y, alpha_z).
  CHECK(A(0, 0) == Approx(A(1, 1)));
  CHECK(A(0, 1) == Approx(-A(1, 0)));
  CHECK(std::hypot(A(0, 0), A(0, 1)) == Approx(drift).epsilon(0.03));
  // Perpendicular to alpha, turned further by the slow precession of the mean axis (0.127 Hz
  // for GEM 8) over the half-span of the 0.2 s line fit.
  double precession_rad_s = 0.0;
  for (const Mode& m : gem8().modes()) {
    if (m.kind == "precession") precession_rad_s = 2.0 * std::numbers::pi * m.inertial_frequency_hz;
  }
  CHECK(std::atan2(A(0, 0), A(0, 1)) == Approx(precession_rad_s * 0.1).epsilon(0.2));
}

TEST_CASE("the misalignment rate map is remembered per rocket, never served stale", "[report]") {
  // The process remembers the last few maps (a batch refits many flights of one rocket), keyed
  // by rocket_fingerprint, thrust model and span. Each model's first map is the reference; the
  // rounds below ask again in a mixed order (test_flight checks the maps against a second
  // formulation).
  const TwoBodyModel gem7(rocket_preset("gem7"));
  const TwoBodyModel couple(gem8().rocket(), ThrustModel::kPureCouple);
  Rocket stiffer = gem8().rocket();
  stiffer.stiffness_N_m_per_rad *= 1.5;
  const TwoBodyModel stiff(stiffer);
  const auto fresh = [](const TwoBodyModel& m, double span_s) {
    Eigen::Matrix2d out;
    std::thread([&] { out = misalignment_rate_map(m, span_s); }).join();
    return out;
  };
  const Eigen::Matrix2d ref8 = fresh(gem8(), 0.2), ref7 = fresh(gem7, 0.2);
  const Eigen::Matrix2d ref_couple = fresh(couple, 0.2), ref_stiff = fresh(stiff, 0.2);
  const Eigen::Matrix2d ref8_short = fresh(gem8(), 0.1);
  // The inputs really differ (otherwise this test could not fail).
  CHECK((ref8 - ref7).norm() > 1e-3 * ref8.norm());
  CHECK((ref8 - ref_couple).norm() > 1e-6 * ref8.norm());
  CHECK((ref8 - ref_stiff).norm() > 1e-6 * ref8.norm());
  CHECK((ref8 - ref8_short).norm() > 1e-3 * ref8.norm());
  for (int round = 0; round < 2; ++round) {
    CHECK(misalignment_rate_map(gem8(), 0.2) == ref8);
    CHECK(misalignment_rate_map(gem7, 0.2) == ref7);
    CHECK(misalignment_rate_map(couple, 0.2) == ref_couple);
    CHECK(misalignment_rate_map(stiff, 0.2) == ref_stiff);
    CHECK(misalignment_rate_map(gem8(), 0.1) == ref8_short);
    CHECK(misalignment_rate_map(gem8(), 0.2) == ref8);
  }
}

TEST_CASE("JSON report: schema lever-fit/3 with the documented keys", "[report][json]") {
  const Report r = gem8_report(Method::kBoth);
  const nlohmann::ordered_json j = to_json(r);
  CHECK(j.begin().key() == "schema");
  CHECK(j["schema"] == "lever-fit/3");
  CHECK(j["input"]["path"] == "lever.csv");
  CHECK(j["rocket"]["name"] == "GEM 8");
  CHECK(j["method"] == "both");
  const FitResult& f = *r.least_squares;
  const char* keys[] = {"theta_n0_mrad", "psi_n0_mrad", "theta_rate_n0_mrad_s", "psi_rate_n0_mrad_s",
                        "alpha_y_mrad", "alpha_z_mrad"};
  for (int k = 0; k < kNumParams; ++k) {
    INFO(keys[k]);
    REQUIRE(j["estimates"].contains(keys[k]));
    CHECK(j["estimates"][keys[k]]["value"].get<double>() == f.value(k));
    CHECK(j["estimates"][keys[k]]["sigma"].get<double>() == f.sigma(k));
    REQUIRE(j["graphical"]["estimates"].contains(keys[k]));
  }
  CHECK(j["mallaunch"]["c_factor"].get<double>() == gem8().momentum_c_factor());
  CHECK(j["mallaunch"]["rate_mrad_s"]["value"].get<double>() > 100.0);
  CHECK(j["mallaunch"]["rate_mrad_s"]["sigma"].get<double>() > 0.0);
  CHECK(j["residuals"]["pitch_rms_mrad"].get<double>() == f.pitch.rms_mrad);
  CHECK(j["residuals"]["yaw_rms_mrad"].get<double>() == f.yaw.rms_mrad);
  const auto& corr = j["correlations"]["matrix"];
  REQUIRE(corr.size() == 6);
  for (int a = 0; a < 6; ++a) {
    CHECK(corr[a][a].get<double>() == 1.0);
    for (int b = 0; b < 6; ++b) CHECK(corr[a][b].get<double>() == Approx(corr[b][a].get<double>()));
  }
  CHECK(j["warnings"].is_array());
  CHECK(j["sigma_basis"] == "white");
  // Round trip through text.
  const auto back = nlohmann::json::parse(j.dump());
  CHECK(back["estimates"]["alpha_z_mrad"]["value"].get<double>() == f.value(kAlphaZ));
}

TEST_CASE("JSON report of the graphical method alone", "[report][json]") {
  const Report r = gem8_report(Method::kGraphical);
  const nlohmann::ordered_json j = to_json(r);
  CHECK(j["method"] == "graphical");
  CHECK(j["sigma_basis"] == "graphical");
  CHECK(j["estimates"]["theta_rate_n0_mrad_s"]["value"].get<double>() == r.graphical->value(kThetaRateN0));
  CHECK(j["residuals"]["pitch_rms_mrad"].get<double>() > 0.05);
  CHECK(j["graphical"]["readings"].contains("pitch_mean_rate"));
}

namespace {
/// The nlohmann tree's text of a report: what json_text and json_line must reproduce.
std::string tree_text(const Report& r, const std::string* description) {
  nlohmann::ordered_json j = to_json(r);
  if (description) j["rocket"]["description"] = *description;
  return j.dump(2) + "\n";
}
std::string tree_line(const Report& r) {
  return to_json(r).dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace);
}
}  // namespace

TEST_CASE("JSON text written directly: the bytes of to_json(report).dump(2) and dump(-1)", "[report][json]") {
  for (const Method m : {Method::kLeastSquares, Method::kGraphical, Method::kBoth}) {
    INFO(std::string(to_string(m)));
    Report r = gem8_report(m);
    CHECK(json_text(r) == tree_text(r, nullptr));
    CHECK(json_line(r) == tree_line(r));
    const std::string description = "GEM 8\n  \"quoted\" \\ tab\there";
    CHECK(json_text(r, &description) == tree_text(r, &description));
    // Strings dump() escapes, UTF-8 it keeps, empty containers, optional numbers.
    r.context.input_path = "dir/\"a\\b\"\n\r\t\b\f\x01\x1f\x7f é ω′ 𝛼.csv";
    r.context.flight.clear();
    r.context.t_max_ms = 1e21;
    r.context.t_eog_ms = -0.0;
    r.context.unknown_metadata = {"", "x"};
    r.warnings.clear();
    CHECK(json_text(r) == tree_text(r, nullptr));
    CHECK(json_line(r) == tree_line(r));
    r.warnings = {"w1", "w2 \"q\""};
    CHECK(json_text(r) == tree_text(r, nullptr));
    CHECK(json_line(r) == tree_line(r));
    std::string line = "{\"head\":1,\"report\":";
    append_json_line(line, r);
    CHECK(line == "{\"head\":1,\"report\":" + tree_line(r));
  }
  // Numbers: every formatting branch of nlohmann's to_chars (fixed, 0.000ddd, exponents with
  // two or three digits, integers as d.0, -0.0, subnormals, the extremes), non-finite as null.
  Report r = gem8_report(Method::kLeastSquares);
  std::vector<double>& acf = r.least_squares->pitch.acf;
  acf = {0.0, -0.0, 1.0, -1.0, 123.0, 0.1, 1.0 / 3.0, 1e-4, 1e-5, 1.5e-5, 1e15, 1e16, 1.25e16, 123456789012345678.0,
         5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 1e100, -1e-100, std::nan(""),
         std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> mantissa(-10.0, 10.0);
  std::uniform_int_distribution<int> exponent(-30, 30);
  std::uniform_int_distribution<std::uint64_t> bits;
  for (int i = 0; i < 4000; ++i) acf.push_back(mantissa(rng) * std::pow(10.0, exponent(rng)));
  for (int i = 0; i < 2000; ++i) {
    const std::uint64_t b = bits(rng);
    double x;
    std::memcpy(&x, &b, sizeof x);
    acf.push_back(x);  // any bit pattern, NaN and infinities included
  }
  CHECK(json_text(r) == tree_text(r, nullptr));
  CHECK(json_line(r) == tree_line(r));
  // Not UTF-8: the same exception as dump(), or the same replacement as dump(-1, replace).
  r.context.flight = "bad \xC3\x28 byte";
  CHECK_THROWS_AS(tree_text(r, nullptr), nlohmann::json::type_error);
  CHECK_THROWS_AS(json_text(r), nlohmann::json::type_error);
  CHECK(json_line(r) == tree_line(r));
  CHECK(json_line(r).find("bad \xEF\xBF\xBD( byte") != std::string::npos);
  std::string line = "{\"head\":1,\"report\":";
  append_json_line(line, r);
  CHECK(line == "{\"head\":1,\"report\":" + tree_line(r));
}

TEST_CASE("JSON tree and text from the same schema: both methods, graphical alone, values", "[report][json]") {
  // to_json (the tree writer) and json_text (the text writer) run the same schema templates;
  // the text must be the tree's dump(2) for every shape of report, and the tree must hold what
  // Python's as_dict has always seen.
  for (const Method m : {Method::kGraphical, Method::kBoth}) {
    INFO(std::string(to_string(m)));
    const Report r = gem8_report(m);
    const nlohmann::ordered_json j = to_json(r);
    CHECK(j.dump(2) + "\n" == json_text(r));
    CHECK(j.dump(-1) == json_line(r));
    const GraphicalResult& g = *r.graphical;
    const auto& ge = j["graphical"]["estimates"]["theta_rate_n0_mrad_s"];
    CHECK(ge["value"].get<double>() == g.value(kThetaRateN0));
    CHECK(ge["ci95"][1].get<double>() == g.value(kThetaRateN0) + stats::kNormal95 * g.sigma(kThetaRateN0));
    CHECK(j["graphical"]["readings"].size() == g.readings.size());
    CHECK(j["graphical"]["curve_terms"].is_number_integer());
    CHECK(j["input"]["pitch_samples"].is_number_unsigned());
    if (m == Method::kGraphical) CHECK(j["interval_factor"].get<double>() == stats::kNormal95);
    // The primary block and the "graphical" block show the same graphical correlations.
    if (m == Method::kGraphical) CHECK(j["correlations"] == j["graphical"]["correlations"]);
  }
  // Non-finite numbers: null in the tree, except the autocorrelation, kept as a float there
  // (as it always was); the text writes null for both, as dump() does.
  Report r = gem8_report(Method::kLeastSquares);
  r.least_squares->chi2 = std::numeric_limits<double>::infinity();
  r.least_squares->pitch.acf = {1.0, std::nan("")};
  const nlohmann::ordered_json j = to_json(r);
  CHECK(j["residuals"]["chi2"].is_null());
  CHECK(j["residuals"]["pitch"]["acf"][1].is_number_float());
  CHECK(j.dump(2) + "\n" == json_text(r));
  // "description" is the last member of "rocket" in the text and in the fallback tree.
  const std::string description = "GEM 8";
  const nlohmann::ordered_json back = nlohmann::ordered_json::parse(json_text(r, &description));
  CHECK(std::prev(back["rocket"].end()).key() == "description");
}

TEST_CASE("terminal table", "[report]") {
  const std::string t = format_table(gem8_report(Method::kBoth));
  for (const char* s : {"Theta_n0", "alpha_z", "95% interval", "Ljung-Box", "noise mrad", "Correlations",
                        "Comparison", "C = 0.27529", "0.27598", "k1 = 1.2154", "I_T = 99.499", "EXCEEDS", "misalignment alone"}) {
    INFO(s);
    CHECK(t.find(s) != std::string::npos);
  }
  CHECK(t.back() == '\n');
}

TEST_CASE("residual CSV: union of instants, data minus model", "[report]") {
  const Report r = gem8_report(Method::kLeastSquares);
  const std::string csv = residuals_csv(r);
  std::istringstream in(csv);
  std::string line;
  int rows = 0, pitch_cells = 0, yaw_cells = 0;
  bool header = false;
  double first_pitch = 0.0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (!header) {
      CHECK(line == "time_ms,pitch_residual_mrad,yaw_residual_mrad");
      header = true;
      continue;
    }
    ++rows;
    const auto c1 = line.find(','), c2 = line.find(',', c1 + 1);
    const std::string p = line.substr(c1 + 1, c2 - c1 - 1), y = line.substr(c2 + 1);
    if (!p.empty()) {
      if (pitch_cells == 0) first_pitch = std::stod(p);
      ++pitch_cells;
    }
    if (!y.empty()) ++yaw_cells;
  }
  CHECK(rows == 30);  // 17 shared + 5 pitch-only + 8 yaw-only instants
  CHECK(pitch_cells == 22);
  CHECK(yaw_cells == 25);
  CHECK(first_pitch == Approx(r.least_squares->pitch.residual_mrad[0]).margin(1e-6));
  // data minus model
  CHECK(r.least_squares->pitch.residual_mrad[0] ==
        Approx(r.samples.pitch.value_mrad[0] - r.least_squares->pitch.model_mrad[0]));
}

TEST_CASE("plot files: PNG and SVG", "[report][plot]") {
  const Report r = gem8_report(Method::kBoth);
  const auto dir = temp_dir("plot");
  const auto png = dir / "fit.png";
  const auto svg = dir / "fit.svg";
  write_plot(png, r);
  write_plot(svg, r);
  REQUIRE(std::filesystem::exists(png));
  CHECK(std::filesystem::file_size(png) > 20000);
  std::ifstream f(png, std::ios::binary);
  char sig[8] = {};
  f.read(sig, 8);
  CHECK(std::string(sig + 1, 3) == "PNG");
  std::ifstream s(svg);
  const std::string text((std::istreambuf_iterator<char>(s)), std::istreambuf_iterator<char>());
  CHECK(text.find("<svg") != std::string::npos);
  CHECK_THROWS_AS(write_plot(dir / "fit.pdf", r), std::invalid_argument);
  CHECK_THROWS_AS(write_plot(dir / "no_such_dir" / "fit.png", r), std::runtime_error);
  // Upper-case extensions are the same formats (one check for every --plot flag).
  write_plot(dir / "FIT.PNG", r);
  std::ifstream upper(dir / "FIT.PNG", std::ios::binary);
  char usig[8] = {};
  upper.read(usig, 8);
  CHECK(std::string(usig + 1, 3) == "PNG");
  // Only the finished figures are left: the session's temporary files are renamed or removed.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    INFO(e.path().string());
    CHECK(e.path().filename().string().front() != '.');
    ++files;
  }
  CHECK(files == 3);
  std::filesystem::remove_all(dir);
}

TEST_CASE("plot file names: .png and .svg in any case, nothing else", "[report][plot]") {
  CHECK(plot_format("a/fit.png") == PlotFormat::kPng);
  CHECK(plot_format("X.PNG") == PlotFormat::kPng);
  CHECK(plot_format("x.Svg") == PlotFormat::kSvg);
  CHECK_FALSE(plot_format("x.pdf"));
  CHECK_FALSE(plot_format("png"));
  CHECK_FALSE(plot_format("x.png.txt"));
  CHECK_NOTHROW(check_plot_name("X.SVG"));
  CHECK_THROWS_AS(check_plot_name("x.jpeg"), std::invalid_argument);
}
