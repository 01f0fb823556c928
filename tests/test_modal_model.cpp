// Tests of the modal model (docs/modal-model.md): uniform-beam modes against the analytic
// eigenvalues, the Galerkin matrices, the GEM 7 equivalent beam and its shipped file, the
// launch transformation, conservation laws of the free flight, and the comparisons with the
// two-body model that justify it (the seed paper's Figs. 5-7).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <complex>
#include <functional>
#include <numbers>
#include <random>

#include <Eigen/Dense>

#include "lever/model/beam_modes.hpp"
#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/io/beam_file.hpp"
#include "lever/model/modal_model.hpp"
#include "lever/model/two_body.hpp"
#include "support/run_command.hpp"

using namespace lever;
using lever::test::run_tool;
using Complex = std::complex<double>;

namespace {

constexpr double kPi = std::numbers::pi;

/// Integral over [0, L] of f by composite Gauss-Legendre (independent of the library's panels).
template <class F>
double integrate(F&& f, double a, double b, int panels = 64) {
  const GaussRule g = gauss_legendre(6);
  const double h = (b - a) / panels;
  double s = 0.0;
  for (int p = 0; p < panels; ++p)
    for (std::size_t i = 0; i < g.nodes.size(); ++i) s += 0.5 * h * g.weights[i] * f(a + h * (p + 0.5 * (g.nodes[i] + 1.0)));
  return s;
}

std::vector<double> grid(double t0, double t1, double dt) {
  std::vector<double> t;
  for (int i = 0; t0 + i * dt <= t1 + 1e-12; ++i) t.push_back(t0 + i * dt);
  return t;
}

/// Least-squares fit z(t) ~ a + b t (+ c cos(w t) + d sin(w t)), complex data.
struct Fit {
  Complex offset, slope;
  double amplitude = 0.0;  ///< largest |c cos + d sin| over a period (0 without w)
};
Fit fit(const std::vector<double>& t, const std::vector<Complex>& z, double w) {
  const int n = static_cast<int>(t.size());
  const int p = w > 0.0 ? 4 : 2;
  Eigen::MatrixXd A(n, p);
  Eigen::VectorXd yr(n), yi(n);
  for (int i = 0; i < n; ++i) {
    A(i, 0) = 1.0;
    A(i, 1) = t[static_cast<std::size_t>(i)];
    if (p == 4) {
      A(i, 2) = std::cos(w * t[static_cast<std::size_t>(i)]);
      A(i, 3) = std::sin(w * t[static_cast<std::size_t>(i)]);
    }
    yr(i) = z[static_cast<std::size_t>(i)].real();
    yi(i) = z[static_cast<std::size_t>(i)].imag();
  }
  const Eigen::VectorXd xr = A.colPivHouseholderQr().solve(yr), xi = A.colPivHouseholderQr().solve(yi);
  Fit f{{xr(0), xi(0)}, {xr(1), xi(1)}, 0.0};
  if (p == 4) {
    const Complex c(xr(2), xi(2)), d(xr(3), xi(3));
    for (int k = 0; k < 720; ++k) f.amplitude = std::max(f.amplitude, std::abs(c * std::cos(k * kPi / 360) + d * std::sin(k * kPi / 360)));
  }
  return f;
}

Complex nose(const ModalSample& s) { return {s.pitch_rad, s.yaw_rad}; }
Complex nose(const NoseAngles& n) { return {n.pitch_rad, n.yaw_rad}; }

Params eog_params(const ModalSample& s, double alpha_y, double alpha_z) {
  Params p;
  p << s.pitch_rad, s.yaw_rad, s.pitch_rate_rad_s, s.yaw_rate_rad_s, alpha_y, alpha_z;
  return p;
}

const Rocket& gem7() {
  static const Rocket r = rocket_preset("gem7");
  return r;
}
const Beam& gem7_beam() {
  static const Beam b = equivalent_beam(gem7());
  return b;
}

/// A uniform beam from x = 0 (P at its aft end) to L, Q at the nose.
Beam uniform_beam(double L, double mu, double ei) {
  Beam b;
  b.name = "uniform";
  b.x_aft_m = 0.0;
  b.x_Q_m = L;
  b.axial_inertia_kg_m2 = 0.1;
  b.damping_s = 0.0;
  b.segments = {{L, mu, ei}};
  return b;
}

}  // namespace

TEST_CASE("uniform-beam eigenvalues found by root-finding match the analytic ones", "[modal]") {
  const std::vector<double> ff = free_free_roots(3);
  REQUIRE(ff.size() == 3);
  CHECK(std::abs(ff[0] - 4.730040745) < 1e-6);
  CHECK(std::abs(ff[1] - 7.853204624) < 1e-6);
  CHECK(std::abs(ff[2] - 10.99560784) < 1e-6);
  for (double L : {1.0, 3.115}) {
    const UniformBeamModes pinned(L, {0.0, L}, 3);
    const UniformBeamModes free(L, {}, 3);
    for (int k = 0; k < 3; ++k) {
      CHECK(std::abs(pinned.beta_L(k) - (k + 1) * kPi) < 1e-6);  // sin(beta L) = 0
      CHECK(std::abs(free.beta_L(k) - ff[static_cast<std::size_t>(k)]) < 1e-6);
      CHECK(std::abs(std::cos(free.beta_L(k)) * std::cosh(free.beta_L(k)) - 1.0) < 1e-6);
    }
    CHECK(pinned.rigid_count() == 0);
    CHECK(free.rigid_count() == 2);
  }
}

TEST_CASE("uniform-beam mode shapes are normalised, orthogonal and meet their boundary conditions", "[modal]") {
  const double L = 3.115;
  // The launcher case: pinned at interior points (P, Q of the GEM 7 beam), overhangs free.
  const Beam& b = gem7_beam();
  struct Case {
    const char* name;
    UniformBeamModes modes;
  };
  std::vector<Case> cases;
  cases.push_back({"pinned-pinned", UniformBeamModes(L, {0.0, L}, 3)});
  cases.push_back({"free-free", UniformBeamModes(L, {}, 3)});
  cases.push_back({"launcher", UniformBeamModes(b.length_m(), {-b.x_aft_m, b.x_Q_m - b.x_aft_m}, 3)});
  for (const Case& c : cases) {
    INFO(c.name);
    const UniformBeamModes& m = c.modes;
    const double len = m.length();
    // All shapes: elastic, then rigid.
    std::vector<std::function<double(double, int)>> shapes;
    for (int k = 0; k < m.size(); ++k) shapes.push_back([&m, k](double x, int d) { return m.shape(k, x, d); });
    for (int r = 0; r < m.rigid_count(); ++r) shapes.push_back([&m, r](double x, int d) { return m.rigid_shape(r, x, d); });
    for (std::size_t i = 0; i < shapes.size(); ++i) {
      for (std::size_t j = 0; j <= i; ++j) {
        const double g = integrate([&](double x) { return shapes[i](x, 0) * shapes[j](x, 0); }, 0.0, len) / len;
        CHECK(std::abs(g - (i == j ? 1.0 : 0.0)) < 1e-10);
      }
    }
    for (int k = 0; k < m.size(); ++k) {
      // Rayleigh quotient of the shape equals beta^4: shape and eigenvalue belong together.
      // (split at the pins, where the third derivative jumps)
      std::vector<double> cuts{0.0};
      for (double p : m.pins())
        if (p > 0.0 && p < len) cuts.push_back(p);
      cuts.push_back(len);
      double num = 0.0;
      for (std::size_t c = 0; c + 1 < cuts.size(); ++c)
        num += integrate([&](double x) { return std::pow(m.shape(k, x, 2), 2); }, cuts[c], cuts[c + 1]);
      CHECK(num / len == Approx(std::pow(m.beta(k), 4)).epsilon(1e-9));
      const double b3 = std::pow(m.beta(k), 3), b2 = m.beta(k) * m.beta(k);
      for (double p : m.pins()) {
        CHECK(std::abs(m.shape(k, p, 0)) < 1e-10);
        CHECK(m.shape(k, m.pins().front(), 1) > 0.0);  // sign convention
      }
      for (double end : {0.0, len}) {
        const bool pinned = std::find(m.pins().begin(), m.pins().end(), end) != m.pins().end();
        CHECK(std::abs(m.shape(k, end, 2)) < 1e-9 * b2);                 // no moment at an end
        if (!pinned) CHECK(std::abs(m.shape(k, end, 3)) < 1e-9 * b3);    // no shear at a free end
      }
    }
  }
  // Pinned-pinned shapes are sqrt(2) sin(n pi x / L).
  const UniformBeamModes pp(L, {0.0, L}, 3);
  for (int k = 0; k < 3; ++k)
    for (double x : {0.1, 0.77, 1.5, 2.9}) CHECK(pp.shape(k, x) == Approx(std::sqrt(2.0) * std::sin((k + 1) * kPi * x / L)).margin(1e-9));
}

TEST_CASE("Galerkin matrices of a uniform beam give the uniform-beam frequencies in both phases", "[modal]") {
  const double L = 2.5, mu = 30.0, ei = 2e6;
  const ModalModel m(uniform_beam(L, mu, ei), 0.0, 0.0, 3);
  const std::vector<double> ff = free_free_roots(3);
  const auto f_free = m.frequencies_hz(ModalPhase::kFreeFlight);
  const auto f_guid = m.frequencies_hz(ModalPhase::kGuidance);
  for (int k = 0; k < 3; ++k) {
    const double scale = std::sqrt(ei / (mu * std::pow(L, 4))) / (2 * kPi);
    CHECK(f_free[static_cast<std::size_t>(k)] == Approx(std::pow(ff[static_cast<std::size_t>(k)], 2) * scale).epsilon(1e-9));
    CHECK(f_guid[static_cast<std::size_t>(k)] == Approx(std::pow((k + 1) * kPi, 2) * scale).epsilon(1e-9));
  }
}

TEST_CASE("the GEM 7 equivalent beam matches the two-body data and is the shipped file", "[modal]") {
  const Rocket& r = gem7();
  const Beam& b = gem7_beam();
  const RigidBody* bodies[2] = {&r.body1, &r.body2};
  const double centres[2] = {r.body1.r_m, r.body1.r_m + r.body1.l_m + r.body2.r_m};
  const double cuts[3] = {b.x_aft_m, b.segments.front().x_end_m, b.x_nose_m()};
  for (int j = 0; j < 2; ++j) {
    const MassProperties p = mass_properties(b, cuts[j], cuts[j + 1]);
    CHECK(p.mass_kg == Approx(bodies[j]->mass_kg).epsilon(1e-12));
    CHECK(p.centre_m == Approx(centres[j]).epsilon(1e-12));
    CHECK(p.inertia_kg_m2 == Approx(bodies[j]->transverse_inertia_kg_m2).epsilon(1e-12));
  }
  const DerivedQuantities d = derive(r);
  CHECK(mass_properties(b).inertia_kg_m2 == Approx(d.I_T_kg_m2).epsilon(1e-12));
  CHECK(mass_properties(b).centre_m == Approx(d.l_C_m).epsilon(1e-12));
  CHECK(b.axial_inertia_kg_m2 == Approx(d.I_A_kg_m2).epsilon(1e-12));
  CHECK(b.x_Q_m == Approx(d.d_m).epsilon(1e-12));

  // The two-body bending frequency without spin or thrust, and the beam's first free-free mode.
  const double f2b = two_body_bending_frequency_hz(r);
  CHECK(f2b == Approx(92.46).margin(0.01));
  const ModalModel m(b, 0.0, 0.0, 3);
  CHECK(m.frequencies_hz(ModalPhase::kFreeFlight).front() == Approx(f2b).epsilon(1e-9));
  // Its shape: the ratio of the two bodies' best-fit rotations, as in the two-body mode.
  const Eigen::MatrixXd M = m.equations(ModalPhase::kFreeFlight, 0, 0, 0).M.topLeftCorner(3, 3);
  const Eigen::MatrixXd K = m.equations(ModalPhase::kFreeFlight, 0, 0, 0).K.topLeftCorner(3, 3);
  const Eigen::VectorXd v = Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd>(K, M).eigenvectors().col(0);
  const double ratio = m.rotation_row(ModalPhase::kFreeFlight, cuts[0], cuts[1]).dot(v) /
                       m.rotation_row(ModalPhase::kFreeFlight, cuts[1], cuts[2]).dot(v);
  CHECK(ratio == Approx(two_body_mode_rotation_ratio(r)).epsilon(1e-9));
  CHECK(two_body_mode_rotation_ratio(r) == Approx(-0.679).margin(0.001));
  // Truncation: 3 assumed modes against 12 for the same beam.
  const ModalModel m12(b, 0.0, 0.0, 12);
  const double f12 = m12.frequencies_hz(ModalPhase::kFreeFlight).front();
  INFO("free-free f1: 3 modes " << f2b << " Hz, 12 modes " << f12 << " Hz");
  CHECK(std::abs(f12 / f2b - 1.0) < 0.005);

  // The shipped file is this construction (10 significant digits).
  const Beam shipped = load_beam_file(std::string(LEVER_SOURCE_DIR) + "/datasets/gem7-beam.toml");
  CHECK(shipped.name == b.name);
  CHECK(shipped.x_aft_m == Approx(b.x_aft_m).epsilon(1e-9));
  CHECK(shipped.x_Q_m == Approx(b.x_Q_m).epsilon(1e-9));
  CHECK(shipped.axial_inertia_kg_m2 == Approx(b.axial_inertia_kg_m2).epsilon(1e-9));
  CHECK(shipped.damping_s == Approx(b.damping_s).epsilon(1e-9));
  REQUIRE(shipped.segments.size() == b.segments.size());
  for (std::size_t i = 0; i < b.segments.size(); ++i) {
    CHECK(shipped.segments[i].x_end_m == Approx(b.segments[i].x_end_m).epsilon(1e-9));
    CHECK(shipped.segments[i].mass_per_length_kg_m == Approx(b.segments[i].mass_per_length_kg_m).epsilon(1e-9));
    CHECK(shipped.segments[i].EI_N_m2 == Approx(b.segments[i].EI_N_m2).epsilon(1e-9));
  }
  // Round trip of the writer.
  const Beam again = parse_beam_toml(format_beam_toml(b, "round trip"), "round-trip");
  CHECK(again.segments.back().EI_N_m2 == Approx(b.segments.back().EI_N_m2).epsilon(1e-9));
}

TEST_CASE("beam files: problems are reported with the key and line", "[modal]") {
  const std::string good = format_beam_toml(gem7_beam(), "");
  auto expect_error = [&](std::string text, const std::string& key, int line) {
    INFO(text);
    try {
      parse_beam_toml(text, "bad.toml");
      FAIL("no error");
    } catch (const InputError& e) {
      CHECK(std::string(e.what()).find(key) != std::string::npos);
      if (line > 0) CHECK(e.line() == line);
    }
  };
  std::string t = good;
  t.replace(t.find("EI_N_m2 = 1"), 11, "EI_N_m2 = -1");
  expect_error(t, "segment[1].EI_N_m2", 12);
  t = good;
  t.replace(t.find("x_Q_m = "), 8, "x_Q_m = 9");
  expect_error(t, "x_Q_m", 3);
  expect_error("name = \"x\"\n[[segment\n", "invalid TOML", 2);
  expect_error("name = \"x\"\nx_aft_m = 0\nx_Q_m = 1\naxial_inertia_kg_m2 = 1\ndamping_s = 0\n", "[[segment]]", 0);
  CHECK_THROWS_AS(load_beam_file("/nonexistent/beam.toml"), InputError);
}

TEST_CASE("the integrated equations are Eq. (7) with the frame's attitude equations", "[modal]") {
  const ModalModel m(gem7_beam(), gem7(), 3);
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  ModalInputs in;
  in.alpha_y_rad = 0.7e-3;
  in.alpha_z_rad = 4.5e-3;
  in.spin_torque_N_m = 3.0;
  in.thrust_N = [](double t) { return 40000.0 + 1e5 * t; };
  for (ModalPhase phase : {ModalPhase::kGuidance, ModalPhase::kFreeFlight}) {
    ModalState s;
    s.phase = phase;
    s.t_s = 0.01;
    s.roll_rad = 0.3;
    s.spin_rad_s = 50.0;
    s.q.resize(3);
    s.q_dot.resize(3);
    for (int k = 0; k < 3; ++k) {
      s.q(k) = 1e-3 * Complex(g(rng), g(rng));
      s.q_dot(k) = 0.3 * Complex(g(rng), g(rng));
    }
    if (phase == ModalPhase::kFreeFlight) {
      s.rate = Complex(0.05, -0.02);
      s.tilt = Complex(1e-3, 2e-4);
    }
    const ModalState d = m.derivative(s, in);
    const double thrust = in.thrust_N(s.t_s + in.guidance_s);
    const double spin_accel = in.spin_torque_N_m / gem7_beam().axial_inertia_kg_m2;
    const Eq7Matrices e = m.equations(phase, s.spin_rad_s, spin_accel, thrust);
    Eigen::VectorXd q(6), qd(6);
    q << s.q.real(), s.q.imag();
    qd << s.q_dot.real(), s.q_dot.imag();
    const Eigen::VectorXd qdd = e.M.lu().solve(e.F * Eigen::Vector2d(in.alpha_y_rad, in.alpha_z_rad) - e.D * qd - e.K * q);
    Eigen::VectorXd got(6);
    got << d.q_dot.real(), d.q_dot.imag();
    CHECK((got - qdd).norm() < 1e-10 * qdd.norm());
    CHECK(d.spin_rad_s == Approx(spin_accel));
    CHECK(d.roll_rad == Approx(s.spin_rad_s));
    if (phase == ModalPhase::kFreeFlight) {
      // Euler's equation of the principal axes, with the thrust torque about C written out.
      const MassProperties mp = m.mass();
      const Complex uP = m.deflection(phase, s.q, 0.0), duP = m.deflection(phase, s.q, 0.0, 1);
      const Complex alpha(in.alpha_z_rad, -in.alpha_y_rad), I(0, 1);
      const Complex torque = I * thrust * ((0.0 - mp.centre_m) * (duP + alpha) - uP);
      const Complex expect = (torque - I * (mp.inertia_kg_m2 - gem7_beam().axial_inertia_kg_m2) * s.spin_rad_s * s.rate) / mp.inertia_kg_m2;
      CHECK(std::abs(d.rate - expect) < 1e-12 * std::abs(expect));
      CHECK(std::abs(d.tilt - std::exp(I * s.roll_rad) * s.rate) < 1e-15);
    }
  }
}

TEST_CASE("on the launcher the spin does not change the vibration seen from the ground", "[modal]") {
  // No rotary inertia and no internal damping: the Coriolis and centrifugal terms of the spinning
  // frame must exactly undo the frame's rotation (a wrong sign of either would show here).
  Beam b = gem7_beam();
  b.damping_s = 0.0;
  const ModalModel spinning(b, gem7().thrust_N, gem7().spin_rate_rad_s, 3);
  const ModalModel still(b, gem7().thrust_N, 0.0, 3);
  ModalInputs in;
  in.mode1_amplitude_m = 1e-3;
  const auto t = grid(-0.0697, 0.0, 0.5e-3);
  const ModalRun a = spinning.simulate(in, t), c = still.simulate(in, t);
  double diff = 0.0, peak = 0.0, yaw = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    diff = std::max(diff, std::abs(nose(a.samples[i]) - nose(c.samples[i])));
    peak = std::max(peak, std::abs(nose(c.samples[i])));
    yaw = std::max(yaw, std::abs(a.samples[i].yaw_rad));
  }
  CHECK(peak > 1e-3);           // about 1.3 mrad of nose pitch for 1 mm
  CHECK(diff < 1e-8 * peak);    // identical up to the integrator's tolerance
  CHECK(yaw < 1e-8 * peak);     // and it stays in the vertical plane
}

TEST_CASE("the launch transformation keeps P and Q on the launch line and the nose continuous", "[modal]") {
  const ModalModel m(gem7_beam(), gem7(), 3);
  ModalInputs in;
  in.mode1_amplitude_m = 1e-3;
  const ModalRun run = m.simulate(in, std::vector<double>{0.0});
  const ModalState& g = run.before_eog.state;
  const ModalState& f = run.after_eog.state;
  // Nose angles and rates: continuous.
  CHECK(std::abs(m.nose_angle(f) - m.nose_angle(g)) < 1e-12 * std::abs(m.nose_angle(g)));
  CHECK(std::abs(m.nose_rate(f) - m.nose_rate(g)) < 1e-12 * std::abs(m.nose_rate(g)));
  CHECK(std::abs(m.nose_rate(g)) > 0.1);  // a real vibration at EOG (rad/s)
  // P and Q: offset from the launch line and transverse velocity, in the launcher frame
  // (principal-axes origin a, tilt b, plus the free-flight deflection).
  const auto [a, b] = m.rigid_fit(g.q);
  const auto [a_dot, b_dot] = m.rigid_fit(g.q_dot);
  const double xc = m.mass().centre_m;
  for (double x : {0.0, gem7_beam().x_Q_m}) {
    const Complex offset = a + b * (x - xc) + m.deflection(ModalPhase::kFreeFlight, f.q, x);
    const Complex velocity = a_dot + b_dot * (x - xc) + m.deflection(ModalPhase::kFreeFlight, f.q_dot, x);
    CHECK(std::abs(offset) < 1e-12 * std::abs(b));
    CHECK(std::abs(velocity) < 1e-12 * std::abs(b_dot));
    CHECK(std::abs(m.deflection(ModalPhase::kGuidance, g.q, x)) < 1e-15);  // pinned on the launcher
  }
  // Angular momentum: the free-flight state carries exactly the guidance state's, computed
  // here by quadrature from the launcher-frame velocities, apart from the axial inertia that
  // tilts with the frame (-i I_A Omega1 tilt).
  Complex H = 0.0;
  const Complex I(0, 1);
  const Beam& beam = gem7_beam();
  std::vector<double> cuts{beam.x_aft_m, 0.0, beam.x_Q_m};
  for (const BeamSegment& seg : beam.segments) cuts.push_back(seg.x_end_m);
  std::sort(cuts.begin(), cuts.end());
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
    const double mu = mass_properties(beam, cuts[c], cuts[c + 1]).mass_kg / (cuts[c + 1] - cuts[c]);
    auto dH = [&](double x) {  // mu (x - x_C) e1 x v, v relative to C (inertial rates, frame axes)
      const Complex v = m.deflection(ModalPhase::kGuidance, g.q_dot, x) +
                        I * g.spin_rad_s * m.deflection(ModalPhase::kGuidance, g.q, x) - (a_dot + I * g.spin_rad_s * a);
      return mu * (x - xc) * I * v;
    };
    H += Complex(integrate([&](double x) { return dH(x).real(); }, cuts[c], cuts[c + 1]),
                 integrate([&](double x) { return dH(x).imag(); }, cuts[c], cuts[c + 1]));
  }
  const Complex G_before = std::exp(I * g.roll_rad) * H;
  const FreeFlightInvariants inv = m.invariants(f);
  const Complex flywheel = -I * beam.axial_inertia_kg_m2 * f.spin_rad_s * f.tilt;
  CHECK(std::abs(inv.angular_momentum - flywheel - G_before) < 1e-9 * std::abs(G_before));
  INFO("axial-inertia jump of the transverse angular momentum at EOG: " << std::abs(flywheel) / std::abs(G_before));
  CHECK(std::abs(flywheel) < 0.01 * std::abs(G_before));
  CHECK(std::abs(inv.principal_axis_residual) < 1e-12);
  CHECK(std::abs(inv.linear_momentum) < 1e-10);
}

TEST_CASE("free flight without thrust and damping conserves energy and angular momentum", "[modal]") {
  Beam b = gem7_beam();
  b.damping_s = 0.0;
  for (double spin : {47.0, 188.5}) {
    INFO("spin " << spin << " rad/s");
    const ModalModel m(b, 0.0, spin, 3);
    // A free-flight state with every coordinate excited: the launch of a vibrating rocket
    // plus the other two modes and a rigid rate.
    ModalInputs in;
    in.mode1_amplitude_m = 1e-3;
    in.rel_tol = 1e-12;  // the drifts below are the integrator's: 1e-8 at the default 1e-9
    in.abs_tol = 1e-16;
    ModalState s = m.simulate(in, std::vector<double>{0.0}).after_eog.state;
    s.q(1) += Complex(2e-4, -1e-4);
    s.q_dot(2) += Complex(0.05, 0.08);
    s.rate += Complex(0.01, 0.02);
    const auto t = grid(0.0, 0.2, 0.01);
    const std::vector<ModalSample> out = m.propagate(s, in, t);
    const FreeFlightInvariants i0 = m.invariants(s);
    const double e_el = i0.energy_J - 0.5 * b.axial_inertia_kg_m2 * spin * spin;  // the part that can change
    double de = 0.0, dh = 0.0, dhx = 0.0, turned = 0.0;
    for (const ModalSample& smp : out) {
      const FreeFlightInvariants i = m.invariants(smp.state);
      de = std::max(de, std::abs(i.energy_J - i0.energy_J) / e_el);
      dh = std::max(dh, std::abs(i.angular_momentum - i0.angular_momentum) / std::abs(i0.angular_momentum));
      dhx = std::max(dhx, std::abs(i.axial_momentum_N_m_s - i0.axial_momentum_N_m_s) / (b.axial_inertia_kg_m2 * spin));
      CHECK(std::abs(i.principal_axis_residual) < 1e-12);
      turned = std::max(turned, std::abs(smp.state.rate - s.rate));
    }
    INFO("relative drifts: energy " << de << ", transverse angular momentum " << dh << ", axial " << dhx);
    CHECK(de < 1e-10);
    CHECK(dh < 1e-10);
    CHECK(dhx < 1e-10);
    // The check is not empty: the transverse angular momentum turns through a large angle in
    // the body frame, and energy moves between the bending and the rigid motion's terms.
    CHECK(turned > 1.5 * std::abs(s.rate));
  }
}

TEST_CASE("thrust misalignment only: modal and two-body nose angles agree within 2% (Figs. 5, 6 dashed)", "[modal]") {
  const ModalModel m(gem7_beam(), gem7(), 3);
  const TwoBodyModel two(gem7());
  ModalInputs in;
  in.alpha_y_rad = 0.677e-3;
  in.alpha_z_rad = 4.5e-3;
  const auto t = grid(0.0, 0.2, 1e-3);
  const ModalRun run = m.simulate(in, t);
  const Params p = eog_params(ModalSample{}, in.alpha_y_rad, in.alpha_z_rad);
  CHECK(std::abs(nose(run.after_eog)) == 0.0);  // no vibration: the rocket leaves the launcher straight
  double diff = 0.0, peak = 0.0, dp = 0.0, pp = 0.0, dy = 0.0, py = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const Complex a = nose(run.samples[i]), b = nose(two.nose_angles(p, t[i]));
    diff = std::max(diff, std::abs(a - b));
    peak = std::max(peak, std::abs(b));
    dp = std::max(dp, std::abs(a.real() - b.real()));
    pp = std::max(pp, std::abs(b.real()));
    dy = std::max(dy, std::abs(a.imag() - b.imag()));
    py = std::max(py, std::abs(b.imag()));
  }
  INFO("max |modal - two-body| = " << diff * 1e3 << " mrad of " << peak * 1e3 << " mrad; pitch " << dp / pp
                                   << ", yaw " << dy / py);
  CHECK(peak > 10e-3);  // about 17 mrad by 200 ms
  CHECK(diff < 0.02 * peak);
  CHECK(dp < 0.02 * pp);
  CHECK(dy < 0.02 * py);
}

namespace {

struct VibrationComparison {
  double amplitude_before, amplitude_after;  // nose vibration, 50 ms each side of EOG
  Complex slope_modal, slope_two_body;       // mean slopes over 0..200 ms
  double rms_detrended, rms_raw;             // of the difference over 0..200 ms
};

VibrationComparison compare_vibration(const Beam& beam, double amplitude_m, double alpha_y, double alpha_z) {
  const ModalModel m(beam, gem7(), 3);
  const TwoBodyModel two(gem7());
  ModalInputs in;
  in.mode1_amplitude_m = amplitude_m;
  in.alpha_y_rad = alpha_y;
  in.alpha_z_rad = alpha_z;
  const auto t = grid(-0.0697, 0.2, 1e-4);
  const ModalRun run = m.simulate(in, t);
  const Params p = eog_params(run.after_eog, alpha_y, alpha_z);
  std::vector<double> tb, ta, tf;
  std::vector<Complex> zb, za, zm, z2;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const Complex z = nose(run.samples[i]);
    if (t[i] < 0.0 && t[i] >= -0.05) {
      tb.push_back(t[i]);
      zb.push_back(z);
    }
    if (t[i] >= 0.0) {
      if (t[i] <= 0.05) {
        ta.push_back(t[i]);
        za.push_back(z);
      }
      tf.push_back(t[i]);
      zm.push_back(z);
      z2.push_back(nose(two.nose_angles(p, t[i])));
    }
  }
  const double w_guid = 2 * kPi * m.frequencies_hz(ModalPhase::kGuidance, gem7().thrust_N).front();
  const double w_free = 2 * kPi * m.frequencies_hz(ModalPhase::kFreeFlight, gem7().thrust_N).front();
  VibrationComparison c;
  c.amplitude_before = fit(tb, zb, w_guid).amplitude;
  c.amplitude_after = fit(ta, za, w_free).amplitude;
  const Fit fm = fit(tf, zm, 0.0), f2 = fit(tf, z2, 0.0);
  c.slope_modal = fm.slope;
  c.slope_two_body = f2.slope;
  double s_det = 0.0, s_raw = 0.0;
  for (std::size_t i = 0; i < tf.size(); ++i) {
    s_raw += std::norm(zm[i] - z2[i]);
    s_det += std::norm((zm[i] - fm.offset - fm.slope * tf[i]) - (z2[i] - f2.offset - f2.slope * tf[i]));
  }
  c.rms_detrended = std::sqrt(s_det / static_cast<double>(tf.size()));
  c.rms_raw = std::sqrt(s_raw / static_cast<double>(tf.size()));
  return c;
}

}  // namespace

TEST_CASE("vibration from the launcher: its amplitude changes at EOG and the two-body model agrees (Fig. 7)",
          "[modal]") {
  SECTION("first mode excited, no misalignment") {
    const VibrationComparison c = compare_vibration(gem7_beam(), 1e-3, 0.0, 0.0);
    const double slope_error = std::abs(c.slope_modal - c.slope_two_body) / std::abs(c.slope_two_body);
    INFO("nose vibration amplitude before EOG " << c.amplitude_before * 1e3 << " mrad, after " << c.amplitude_after * 1e3
                                                << " mrad; mean slope modal " << c.slope_modal * 1e3 << ", two-body "
                                                << c.slope_two_body * 1e3 << " mrad/s (" << slope_error
                                                << "); RMS difference detrended " << c.rms_detrended * 1e3
                                                << " mrad, raw " << c.rms_raw * 1e3 << " mrad");
    // The paper's observation: the vibration amplitude changes at EOG (about -33% here).
    CHECK(std::abs(c.amplitude_after / c.amplitude_before - 1.0) > 0.2);
    // Agreement: the mallaunch (mean slope) and the vibration (detrended histories).
    CHECK(std::abs(c.slope_two_body) > 0.03);  // rad/s: the vibration makes a real mallaunch
    CHECK(slope_error < 0.05);
    CHECK(c.rms_detrended < 0.10 * c.amplitude_after);
  }
  SECTION("combined with the paper's misalignment, the two effects out of phase as in Fig. 7") {
    const VibrationComparison vib = compare_vibration(gem7_beam(), 2e-3, 0.0, 0.0);
    const VibrationComparison c = compare_vibration(gem7_beam(), 2e-3, 0.677e-3, 4.5e-3);
    INFO("mean slope modal " << c.slope_modal * 1e3 << ", two-body " << c.slope_two_body * 1e3 << " mrad/s");
    CHECK(std::abs(c.slope_modal) < 0.5 * std::abs(vib.slope_modal));  // partly cancelled, as in the paper
    // Measured against the vibration-induced slope (the total is a near-cancellation).
    CHECK(std::abs(c.slope_modal - c.slope_two_body) < 0.05 * std::abs(vib.slope_two_body));
    CHECK(c.rms_detrended < 0.10 * c.amplitude_after);
  }
  SECTION("a beam with uniform EI misses the two-body mode shape and the mallaunch by more than 5%") {
    // The test above can fail: the stiffness distribution decides how much angular momentum
    // a given nose rate carries at EOG (docs/modal-model.md, M7).
    const VibrationComparison c = compare_vibration(equivalent_beam(gem7(), BeamStiffness::kUniform), 1e-3, 0.0, 0.0);
    const double slope_error = std::abs(c.slope_modal - c.slope_two_body) / std::abs(c.slope_two_body);
    INFO("uniform EI: mean-slope difference " << slope_error);
    CHECK(slope_error > 0.05);
  }
}

TEST_CASE("variable spin and thrust are integrated", "[modal]") {
  const ModalModel m(gem7_beam(), gem7(), 3);
  ModalInputs in;
  in.mode1_amplitude_m = 1e-3;
  in.alpha_z_rad = 4.5e-3;
  const auto t = grid(-0.0697, 0.1, 5e-3);
  const ModalRun constant = m.simulate(in, t);
  ModalInputs same = in;
  same.thrust_N = [](double) { return 46720.0; };
  const ModalRun explicit_thrust = m.simulate(same, t);
  CHECK(std::abs(nose(explicit_thrust.samples.back()) - nose(constant.samples.back())) < 1e-15);

  ModalInputs varying = in;
  varying.spin_torque_N_m = 2.0;                             // 4.9 rad/s^2 on I_A = 0.406
  varying.thrust_N = [](double t) { return 30000.0 + 2e5 * t; };  // rising thrust
  const ModalRun v = m.simulate(varying, t);
  const double spin_accel = 2.0 / gem7_beam().axial_inertia_kg_m2;
  CHECK(v.after_eog.state.spin_rad_s == Approx(47.0 + spin_accel * 0.0697).epsilon(1e-10));
  CHECK(v.after_eog.state.roll_rad == Approx(0.0).margin(1e-9));  // Phi = 0 at EOG
  CHECK(v.samples.back().state.spin_rad_s == Approx(47.0 + spin_accel * (0.0697 + t.back())).epsilon(1e-10));
  CHECK(std::abs(nose(v.samples.back()) - nose(constant.samples.back())) > 1e-4);  // it matters
}

TEST_CASE("lever-sim --model modal writes the modal flight", "[modal][cli]") {
  const std::string base = "--rocket gem7 --model modal --mode1-amplitude-mm 1 --alpha-z-mrad 4.5 --t-end-ms 200 --dt-ms 2";
  const auto r = run_tool("lever-sim", base);
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const LeverRecord rec = parse_lever_csv(r.out, "modal");
  REQUIRE(rec.pitch.time_ms.size() == 101);
  // Same numbers as the library.
  const ModalModel m(gem7_beam(), gem7(), 3);
  ModalInputs in;
  in.mode1_amplitude_m = 1e-3;
  in.alpha_z_rad = 4.5e-3;
  const ModalRun run = m.simulate(in, std::vector<double>{0.0, 0.2});
  CHECK(rec.pitch.value_mrad.front() == Approx(run.samples[0].pitch_rad * 1e3).margin(1e-6));
  CHECK(rec.yaw.value_mrad.back() == Approx(run.samples[1].yaw_rad * 1e3).margin(1e-5));
  // --beam with the shipped file gives the same flight; --guidance-ms changes it.
  const auto with_file = run_tool("lever-sim", base + " --beam " + std::string(LEVER_SOURCE_DIR) + "/datasets/gem7-beam.toml");
  REQUIRE(with_file.exit_code == 0);
  const LeverRecord rf = parse_lever_csv(with_file.out, "file");
  CHECK(rf.pitch.value_mrad.back() == Approx(rec.pitch.value_mrad.back()).margin(1e-5));
  const auto shorter = run_tool("lever-sim", base + " --guidance-ms 60");
  REQUIRE(shorter.exit_code == 0);
  CHECK(std::abs(parse_lever_csv(shorter.out, "s").pitch.value_mrad.front() - rec.pitch.value_mrad.front()) > 0.01);
  // Refusals: modal flags without the modal model, EOG angles with it, a bad beam file.
  for (const std::string& args : {std::string("--rocket gem7 --guidance-ms 50"), std::string("--rocket gem7 --beam x.toml"),
                                  std::string("--rocket gem7 --model modal --pitch-rate0-mrad-s 100"),
                                  std::string("--rocket gem7 --model modal --beam /nonexistent.toml"),
                                  std::string("--rocket gem7 --model modal --guidance-ms -1")}) {
    const auto bad = run_tool("lever-sim", args);
    INFO(args << ": " << bad.err);
    // A beam file that cannot be read is a bad input file (3, as in lever-fit); the rest are requests (2).
    CHECK(bad.exit_code == (args.find("nonexistent") != std::string::npos ? 3 : 2));
    CHECK(bad.out.empty());
    CHECK(bad.err.rfind("lever-sim: ", 0) == 0);
  }
}
