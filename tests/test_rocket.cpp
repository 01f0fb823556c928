// Rocket parameters: presets vs shipped TOML files, derived quantities vs hand arithmetic
// and the seed paper's printed values, and every validation error naming its key.
#include <catch2/catch.hpp>

#include <cmath>
#include <string>

#include "lever/errors.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/model/rocket.hpp"
#include "support/gem8_toml.hpp"

using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;
using lever::InputError;
using lever::Rocket;

namespace {

const std::string kDatasets = std::string(LEVER_SOURCE_DIR) + "/datasets";

using lever::test::kGem8Toml;

/// kGem8Toml with the first line starting with `prefix` replaced by `line` ("" deletes it).
std::string with_line(const std::string& prefix, const std::string& line, const std::string& after_table = "") {
  std::string text = "\n" + kGem8Toml;  // so that the first line also follows a newline
  const size_t from = after_table.empty() ? 0 : text.find(after_table);
  REQUIRE(from != std::string::npos);
  const size_t pos = text.find("\n" + prefix, from);
  REQUIRE(pos != std::string::npos);
  const size_t end = text.find('\n', pos + 1);
  text.replace(pos + 1, end - pos, line.empty() ? "" : line + "\n");
  return text.substr(1);
}

/// The InputError that parsing `text` throws (fails the test when none is thrown).
InputError parse_error(const std::string& text) {
  try {
    lever::parse_rocket_toml(text, "test.toml");
  } catch (const InputError& e) {
    return e;
  }
  FAIL("parse_rocket_toml accepted the text");
  throw std::logic_error("unreachable");
}

void require_same(const Rocket& a, const Rocket& b) {
  CHECK(a.name == b.name);
  for (auto [x, y] : {std::pair{a.body1, b.body1}, std::pair{a.body2, b.body2}}) {
    CHECK(x.mass_kg == y.mass_kg);
    CHECK(x.axial_inertia_kg_m2 == y.axial_inertia_kg_m2);
    CHECK(x.transverse_inertia_kg_m2 == y.transverse_inertia_kg_m2);
    CHECK(x.r_m == y.r_m);
    CHECK(x.l_m == y.l_m);
    CHECK(x.radius_m == y.radius_m);
  }
  CHECK(a.stiffness_N_m_per_rad == b.stiffness_N_m_per_rad);
  CHECK(a.damping_N_m_s_per_rad == b.damping_N_m_s_per_rad);
  CHECK(a.thrust_N == b.thrust_N);
  CHECK(a.spin_rate_rad_s == b.spin_rate_rad_s);
}

}  // namespace

TEST_CASE("rocket presets equal the shipped TOML files", "[rocket]") {
  require_same(lever::rocket_preset("gem7"), lever::load_rocket_file(kDatasets + "/gem7.toml"));
  require_same(lever::rocket_preset("gem8"), lever::load_rocket_file(kDatasets + "/gem8.toml"));
  CHECK(lever::preset_names() == std::vector<std::string>{"gem7", "gem8"});
}

TEST_CASE("unknown preset names the presets", "[rocket]") {
  CHECK_THROWS_WITH(lever::rocket_preset("gem9"), Contains("gem7") && Contains("gem8"));
}

TEST_CASE("GEM 8 derived quantities match hand arithmetic and the seed paper", "[rocket]") {
  const auto q = lever::derive(lever::rocket_preset("gem8"));
  // Hand arithmetic from formats.md section 2 with the GEM 8 numbers.
  const double m = 50.51 + 64.35;                 // 114.86
  const double sigma = 50.51 * 64.35 / m;         // 28.2982...
  const double c1_c2 = 0.9376 + 0.7393;           // l1 + r2 = 1.6769
  const double i_t = 14.837 + 5.088 + sigma * c1_c2 * c1_c2;
  CHECK(q.m_kg == Approx(114.86));
  CHECK(q.sigma_kg == Approx(sigma));
  CHECK(q.sigma_kg == Approx(28.2982).epsilon(1e-5));
  CHECK(q.I_T_kg_m2 == Approx(i_t));
  CHECK(q.I_A_kg_m2 == Approx(0.227 + 0.194));
  // The seed paper (section on GEM 8) prints I_T = 99.5 kg-m^2 and I_A = 0.421 kg-m^2.
  CHECK(std::round(q.I_T_kg_m2 * 10.0) / 10.0 == 99.5);
  CHECK(std::round(q.I_A_kg_m2 * 1000.0) / 1000.0 == 0.421);
  CHECK(q.l_C_m == Approx((0.9376 * 50.51 + (0.9376 + 0.9376 + 0.7393) * 64.35) / m));
  CHECK(q.d1_m == Approx(1.8752));
  CHECK(q.d2_m == Approx(0.4039));
  CHECK(q.d_m == Approx(2.2791));
  CHECK(q.k1 == Approx(2.2791 / 1.8752));
  CHECK(q.k2 == Approx(2.2791 / 0.4039));
}

TEST_CASE("GEM 7 derived quantities match the seed paper's Table 1", "[rocket]") {
  const auto q = lever::derive(lever::rocket_preset("gem7"));
  // Table 1 of the seed paper prints the centroidal inertias 99.7 and 0.406 kg-m^2.
  CHECK(std::round(q.I_T_kg_m2 * 10.0) / 10.0 == 99.7);
  CHECK(std::round(q.I_A_kg_m2 * 1000.0) / 1000.0 == 0.406);
}

TEST_CASE("describe prints inputs and every derived quantity", "[rocket]") {
  const std::string table = lever::describe(lever::rocket_preset("gem8"));
  for (const char* needle : {"GEM 8", "kg m^2", "rad/s", "sigma", "I_A", "I_T", "l_C", "d1", "d2", "k1", "k2",
                             "99.4", "0.421", "114.86"}) {
    CHECK_THAT(table, Contains(needle));
  }
}

TEST_CASE("the shipped GEM 8 text parses", "[rocket]") {
  require_same(lever::parse_rocket_toml(kGem8Toml, "x.toml"), lever::rocket_preset("gem8"));
}

TEST_CASE("integers are accepted where numbers are expected", "[rocket]") {
  const Rocket r = lever::parse_rocket_toml(with_line("thrust_N", "thrust_N = 46720"), "x.toml");
  CHECK(r.thrust_N == 46720.0);
}

TEST_CASE("a rocket file parsed again gives its own values, never a remembered rocket's", "[rocket]") {
  // Parsed rockets are remembered by text and name (a batch reads one file per flight).
  const Rocket a = lever::parse_rocket_toml(kGem8Toml, "same.toml");
  CHECK(lever::parse_rocket_toml(kGem8Toml, "same.toml").thrust_N == a.thrust_N);
  const Rocket b = lever::parse_rocket_toml(with_line("thrust_N", "thrust_N = 40000.5"), "same.toml");
  CHECK(b.thrust_N == 40000.5);
  CHECK(lever::parse_rocket_toml(kGem8Toml, "same.toml").thrust_N == 46720.0);
  // A bad file stays bad when asked again, and names its own file.
  const std::string bad = with_line("mass_kg", "mass_kg = -3", "[body1]");
  for (int i = 0; i < 2; ++i) {
    try {
      (void)lever::parse_rocket_toml(bad, "bad.toml");
      FAIL("accepted");
    } catch (const InputError& e) {
      CHECK(e.file() == "bad.toml");
    }
  }
}

TEST_CASE("unknown keys are ignored", "[rocket]") {
  CHECK_NOTHROW(lever::parse_rocket_toml(kGem8Toml + "colour = \"red\"\n[extra]\nx = 1\n", "x.toml"));
}

TEST_CASE("negative mass is rejected naming the key and its line", "[rocket][validation]") {
  const InputError e = parse_error(with_line("mass_kg", "mass_kg = -3", "[body1]"));
  CHECK(e.problem() == "body1.mass_kg must be positive (got -3)");
  CHECK(e.file() == "test.toml");
  CHECK(e.line() == 3);
  CHECK(e.column() == 1);
  CHECK_THAT(std::string(e.what()), Contains("test.toml:3:1: body1.mass_kg"));
}

TEST_CASE("zero inertia is rejected naming the key", "[rocket][validation]") {
  CHECK_THAT(parse_error(with_line("axial_inertia_kg_m2", "axial_inertia_kg_m2 = 0.0", "[body2]")).problem(),
             Contains("body2.axial_inertia_kg_m2 must be positive"));
  CHECK_THAT(parse_error(with_line("transverse_inertia_kg_m2", "transverse_inertia_kg_m2 = 0", "[body1]")).problem(),
             Contains("body1.transverse_inertia_kg_m2 must be positive"));
}

TEST_CASE("transverse inertia below half the axial one is rejected", "[rocket][validation]") {
  CHECK_THAT(parse_error(with_line("transverse_inertia_kg_m2", "transverse_inertia_kg_m2 = 0.05", "[body2]")).problem(),
             Contains("body2.transverse_inertia_kg_m2 must be at least half"));
}

TEST_CASE("d2 <= 0 is rejected naming the keys", "[rocket][validation]") {
  const InputError e = parse_error(with_line("l_m", "l_m = -0.7393", "[body2]"));
  CHECK_THAT(e.problem(), Contains("body2.l_m") && Contains("d2") && Contains("must be positive"));
  CHECK(e.line() == 14);
  CHECK_THAT(parse_error(with_line("l_m", "l_m = -1.0", "[body1]")).problem(), Contains("body1.l_m") && Contains("d1"));
}

TEST_CASE("joint spin and finiteness checks", "[rocket][validation]") {
  CHECK_THAT(parse_error(with_line("stiffness_N_m_per_rad", "stiffness_N_m_per_rad = 0")).problem(),
             Contains("joint.stiffness_N_m_per_rad must be positive"));
  CHECK_THAT(parse_error(with_line("damping_N_m_s_per_rad", "damping_N_m_s_per_rad = -1")).problem(),
             Contains("joint.damping_N_m_s_per_rad must not be negative"));
  CHECK(parse_error(with_line("spin_rate_rad_s", "spin_rate_rad_s = 0.0")).problem() ==
        "flight.spin_rate_rad_s must be nonzero: the closed-form model is for spinning rockets");
  CHECK_THAT(parse_error(with_line("thrust_N", "thrust_N = inf")).problem(), Contains("flight.thrust_N must be finite"));
  CHECK_THAT(parse_error(with_line("r_m", "r_m = nan", "[body1]")).problem(), Contains("body1.r_m must be finite"));
  CHECK_NOTHROW(lever::parse_rocket_toml(with_line("damping_N_m_s_per_rad", "damping_N_m_s_per_rad = 0"), "x"));
}

TEST_CASE("a missing key is named", "[rocket][validation]") {
  const InputError e = parse_error(with_line("radius_m", "", "[body2]"));
  CHECK(e.problem() == "missing key body2.radius_m");
  CHECK(e.line() == 9);  // the [body2] header, where the key belongs
  CHECK(parse_error(with_line("name", "")).problem() == "missing key name");
  std::string no_joint = kGem8Toml;
  no_joint.replace(no_joint.find("[joint]"), 7, "[joints]");
  CHECK_THAT(parse_error(no_joint).problem(), Contains("[joint]"));
}

TEST_CASE("a value of the wrong type is named", "[rocket][validation]") {
  const InputError e = parse_error(with_line("mass_kg", "mass_kg = \"heavy\"", "[body2]"));
  CHECK(e.problem() == "body2.mass_kg must be a number (got string)");
  CHECK(e.line() == 10);
  CHECK(parse_error(with_line("name", "name = 8")).problem() == "name must be a string (got integer)");
  CHECK_THAT(parse_error(with_line("thrust_N", "thrust_N = true")).problem(),
             Contains("flight.thrust_N must be a number (got boolean)"));
  std::string body_not_table = with_line("name", "name = \"x\"\nbody1 = 3");
  body_not_table.replace(body_not_table.find("[body1]"), 7, "[spare]");
  CHECK_THAT(parse_error(body_not_table).problem(), Contains("body1 must be a table"));
}

TEST_CASE("malformed TOML reports its line", "[rocket][validation]") {
  const InputError e = parse_error(with_line("r_m", "r_m = = 0.9376", "[body1]"));
  CHECK(e.line() == 6);
  CHECK_THAT(e.problem(), Contains("invalid TOML"));
  CHECK_THAT(std::string(e.what()), StartsWith("test.toml:6:"));
}

TEST_CASE("validate() names the key without a position", "[rocket][validation]") {
  Rocket r = lever::rocket_preset("gem8");
  CHECK_NOTHROW(lever::validate(r, "preset"));
  r.body1.mass_kg = -3.0;
  try {
    lever::validate(r, "preset");
    FAIL("validate accepted a negative mass");
  } catch (const InputError& e) {
    CHECK(std::string(e.what()) == "preset: body1.mass_kg must be positive (got -3)");
  }
}

TEST_CASE("resolve_rocket handles presets relative paths and unreadable files", "[rocket]") {
  CHECK(lever::resolve_rocket("gem7").name == "GEM 7");
  CHECK(lever::resolve_rocket("../gem8.toml", kDatasets + "/gem8").name == "GEM 8");
  CHECK(lever::resolve_rocket(kDatasets + "/gem7.toml", "/nonexistent").name == "GEM 7");
  CHECK_THROWS_WITH(lever::resolve_rocket("missing.toml", kDatasets), Contains("missing.toml") && Contains("gem8"));
  CHECK_THROWS_AS(lever::load_rocket_file(kDatasets + "/nope.toml"), InputError);
  CHECK_THROWS_WITH(lever::load_rocket_file(kDatasets + "/nope.toml"),
                    Contains("nope.toml") && Contains("cannot read file"));
}
