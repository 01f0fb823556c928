#pragma once
// The modal model of the seed paper ("The Modal Model", Fig. 4, Eq. (7)): the rocket as a
// slender, spinning Euler-Bernoulli beam (no shear, no rotary inertia) with mass per length
// and bending stiffness piecewise uniform along its axis, thrust as an internal axial force
// and a transverse force at P for misalignment. On the launcher (guidance phase) the bending
// is expanded in the normal modes of a uniform beam pinned at P and Q; in free flight in the
// free-free modes of a uniform beam, about the principal axes of the deformed rocket. The
// equations are integrated numerically (variable spin and thrust allowed) and the state is
// transformed at end-of-guidance so that P and Q do not move transversely and the nose
// angles and rates are continuous. Derivation: docs/modal-model.md (sections M1-M8, cited
// in the code).
//
// Axial coordinate x (m): along the undeformed elastic axis, from P (x = 0, the aft launcher
// support where the thrust acts) towards the nose. Transverse vectors are complex numbers
// v_y + i v_z in the axes of the current reference frame; nose angles Theta_n + i Psi_n
// follow formats.md section 3 (pitch ~ -e_Z, yaw ~ e_Y of the nose axis). Time t is in
// seconds after EOG (negative on the launcher).

#include <complex>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "lever/model/beam_modes.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

/// One uniform piece of a beam, from the previous piece's end (or the aft end) to x_end_m.
struct BeamSegment {
  double x_end_m = 0.0;               ///< forward end of the piece (x from P)
  double mass_per_length_kg_m = 0.0;  ///< mu (>= 0; zero for a piece whose mass is elsewhere)
  double EI_N_m2 = 0.0;               ///< bending stiffness (> 0)
};

/// A piecewise-uniform slender beam: "beam v1" TOML (datasets/gem7-beam.toml).
struct Beam {
  std::string name;
  double x_aft_m = 0.0;               ///< aft end of the beam (<= 0: P is on the beam)
  std::vector<BeamSegment> segments;  ///< contiguous, aft to nose
  double x_Q_m = 0.0;                 ///< forward launcher support Q (0 < x_Q <= nose)
  double axial_inertia_kg_m2 = 0.0;   ///< I_A, carried by the reference frame (section M1)
  double damping_s = 0.0;             ///< Kelvin-Voigt internal damping: moment EI (k + damping_s dk/dt)

  double x_nose_m() const { return segments.empty() ? x_aft_m : segments.back().x_end_m; }
  double length_m() const { return x_nose_m() - x_aft_m; }
};

/// Mass, mass-centre position x and transverse inertia about that centre of the part of a
/// beam in [x0, x1] (point masses on the axis: no rotary inertia).
struct MassProperties {
  double mass_kg = 0.0;
  double centre_m = 0.0;
  double inertia_kg_m2 = 0.0;
};
MassProperties mass_properties(const Beam& beam, double x0, double x1);
MassProperties mass_properties(const Beam& beam);

/// The first value of a beam that is not physical, with the TOML key to blame
/// ("x_Q_m", "segment[2].EI_N_m2"), so that a file reader can name its line.
struct BeamProblem {
  std::string key;
  std::string message;
};
std::optional<BeamProblem> first_beam_problem(const Beam& beam);
/// Throws InputError(source, 0, 0, ...) naming the first non-physical value.
void validate(const Beam& beam, const std::string& source);
/// The beam file (beam v1 TOML): parse_beam_toml, load_beam_file, format_beam_toml are in
/// lever/io/beam_file.hpp.

/// The two-body model's bending frequency without spin, thrust or damping (Hz): the nonzero
/// eigenvalue of linear_matrices() for the rocket with those set to zero.
double two_body_bending_frequency_hz(const Rocket& rocket);

/// The first free-free bending mode of the two-body model without spin, thrust or damping:
/// the ratio a1 / a2 of the two bodies' rotations (docs/modal-model.md section M7).
double two_body_mode_rotation_ratio(const Rocket& rocket);

/// How equivalent_beam() chooses the bending stiffness.
enum class BeamStiffness {
  kModeMatched,  ///< EI of the motor piece and of the forward part chosen so that the first
                 ///< free-free mode has the two-body frequency and rotation ratio (default)
  kUniform,      ///< one EI, matching the frequency only
};

/// The equivalent beam of a two-body rocket (docs/modal-model.md section M7): one uniform
/// piece per body with that body's mass, mass centre and transverse inertia, a massless piece
/// between them, I_A = A1 + A2, damping_s = c / k, and EI such that the first free-free
/// bending mode of the free-flight modal model (3 modes) has two_body_bending_frequency_hz()
/// and (kModeMatched) two_body_mode_rotation_ratio(). Throws ModelError if the two pieces
/// would overlap or P, Q fall off the beam.
Beam equivalent_beam(const Rocket& rocket, BeamStiffness stiffness = BeamStiffness::kModeMatched);

enum class ModalPhase { kGuidance, kFreeFlight };

/// How the free-flight elastic coordinates are found at EOG (section M6).
enum class LaunchTransform {
  kPaperConditions,  ///< P, Q on the launch line and at rest transversely, nose angle and rate
                     ///< continuous: the paper's conditions (exactly 3 modes)
  kMassProjection,   ///< mass-weighted least squares of the deformation (any number of modes)
};

/// Inputs of one launch. Time arguments of thrust_N are seconds since the start of guidance.
struct ModalInputs {
  double guidance_s = 0.0697;      ///< time on the launcher before EOG (paper: 69.7 ms)
  double mode1_amplitude_m = 0.0;  ///< first guidance mode, vertical plane, at the start (M5)
  double alpha_y_rad = 0.0;        ///< thrust misalignment (formats.md section 3)
  double alpha_z_rad = 0.0;
  double spin_torque_N_m = 0.0;            ///< T_A: I_A dOmega1/dt = T_A in both phases
  std::function<double(double)> thrust_N;  ///< F_T(t); empty: the model's constant thrust
  LaunchTransform transform = LaunchTransform::kPaperConditions;
  double rel_tol = 1e-9;   ///< Runge-Kutta-Fehlberg 7(8) error control
  double abs_tol = 1e-13;  ///< (state units: m, m/s, rad, rad/s)
};

/// State of the model. Guidance: q are the pinned-mode coordinates in the frame Pxyz (x axis
/// through P and Q, parallel to the launcher, rolling with the rocket); tilt = rate = 0.
/// Free flight: q are the free-free coordinates in the principal axes Cu1u2u3.
struct ModalState {
  ModalPhase phase = ModalPhase::kGuidance;
  double t_s = 0.0;                  ///< seconds after EOG
  double roll_rad = 0.0;             ///< Phi (0 at EOG)
  double spin_rad_s = 0.0;           ///< Omega1
  std::complex<double> tilt{0, 0};   ///< Theta + i Psi of the reference frame (3-2-1, small)
  std::complex<double> rate{0, 0};   ///< Omega2 + i Omega3, frame axes
  Eigen::VectorXcd q, q_dot;         ///< y + i z generalized coordinates and their rates
};

struct ModalSample {
  ModalState state;
  double pitch_rad = 0.0, yaw_rad = 0.0;            ///< Theta_n, Psi_n
  double pitch_rate_rad_s = 0.0, yaw_rate_rad_s = 0.0;
};

struct ModalRun {
  std::vector<ModalSample> samples;  ///< at the requested times (t = 0: after the transformation)
  ModalSample before_eog;            ///< last guidance state (t = 0)
  ModalSample after_eog;             ///< first free-flight state (t = 0)
};

/// The real 2n x 2n matrices of Eq. (7), M q'' + D q' + K q = F alpha, for the real
/// coordinates (Re q, Im q) and alpha = (alpha_y, alpha_z).
struct Eq7Matrices {
  Eigen::MatrixXd M, D, K;
  Eigen::MatrixXd F;  ///< 2n x 2
};

/// Conserved quantities of the free flight without thrust and damping (section M8), computed
/// by quadrature from the beam's positions and velocities, not from the model's matrices.
struct FreeFlightInvariants {
  double energy_J = 0.0;                    ///< kinetic (about C) + strain energy
  std::complex<double> angular_momentum{};  ///< transverse, about C, ground axes (Y + i Z)
  double axial_momentum_N_m_s = 0.0;        ///< about the rocket axis
  std::complex<double> linear_momentum{};   ///< of the motion relative to C (must be 0)
  std::complex<double> principal_axis_residual{};  ///< integral mu x' u dx (must be 0)
};

/// The model of one beam with one nominal thrust and spin. Immutable after construction;
/// safe to share between threads.
class ModalModel {
 public:
  static constexpr int kMaxModes = 12;

  /// modes: bending modes per plane in each phase (paper: 3).
  ModalModel(Beam beam, double thrust_N, double spin_rad_s, int modes = 3);
  ModalModel(Beam beam, const Rocket& flight, int modes = 3)
      : ModalModel(std::move(beam), flight.thrust_N, flight.spin_rate_rad_s, modes) {}

  const Beam& beam() const { return beam_; }
  int modes() const { return n_; }
  double thrust_N() const { return thrust_N_; }
  double spin_rad_s() const { return spin_rad_s_; }
  const MassProperties& mass() const { return mass_; }

  /// Assumed-mode shape k (or its derivative) at x: pinned uniform-beam mode in guidance,
  /// free-free mode minus its mass-weighted rigid part in free flight (section M4).
  double shape(ModalPhase phase, int k, double x, int deriv = 0) const;
  /// Deflection sum_k q_k shape_k at x (complex y + i z).
  std::complex<double> deflection(ModalPhase phase, const Eigen::VectorXcd& q, double x, int deriv = 0) const;
  /// The uniform-beam modes behind the shapes (beam coordinate xi = x - x_aft).
  const UniformBeamModes& uniform_modes(ModalPhase phase) const;

  /// Eq. (7) at the given spin, spin acceleration and thrust (section M5).
  Eq7Matrices equations(ModalPhase phase, double spin_rad_s, double spin_accel_rad_s2, double thrust_N) const;
  /// Natural frequencies (Hz) without spin, with the given thrust (follower part included).
  std::vector<double> frequencies_hz(ModalPhase phase, double thrust_N = 0.0) const;
  /// Bending stiffness matrix integral EI psi_j'' psi_k'' dx over [x0, x1] (x0, x1 should be
  /// piece ends, P or Q, so that no piece is cut).
  Eigen::MatrixXd stiffness_matrix(ModalPhase phase, double x0, double x1) const;
  /// Row r with r . q = mass-weighted best-fit rotation (slope) of the part [x0, x1] of the
  /// deflection q, about that part's mass centre: integral mu (x - x_c) u dx / J.
  Eigen::RowVectorXd rotation_row(ModalPhase phase, double x0, double x1) const;

  /// Mass-weighted best-fit line of a guidance deflection q: u ~ a + b (x - x_C) (section M6).
  std::pair<std::complex<double>, std::complex<double>> rigid_fit(const Eigen::VectorXcd& q) const;
  /// The transformation at EOG (section M6): the free-flight state from the last guidance state.
  ModalState launch(const ModalState& guidance, LaunchTransform transform = LaunchTransform::kPaperConditions) const;

  /// Nose angles Theta_n + i Psi_n and their rates of a state (section M2).
  std::complex<double> nose_angle(const ModalState& s) const;
  std::complex<double> nose_rate(const ModalState& s) const;

  /// The first guidance mode's initial state for amplitude A (section M5), t = -guidance_s.
  ModalState initial_state(const ModalInputs& in) const;

  /// The time derivative of a state (the integrated equations; section M5).
  ModalState derivative(const ModalState& s, const ModalInputs& in) const;

  /// Launch: integrate the guidance phase from -guidance_s to 0, transform, integrate the free
  /// flight, sampling at t_s (sorted, >= -guidance_s; seconds after EOG).
  ModalRun simulate(const ModalInputs& in, std::span<const double> t_s) const;
  /// Integrate a free-flight state to the times t_s (sorted, >= s.t_s).
  std::vector<ModalSample> propagate(const ModalState& s, const ModalInputs& in, std::span<const double> t_s) const;

  FreeFlightInvariants invariants(const ModalState& s) const;

  ModalSample sample(const ModalState& s) const;

  struct Phase;  ///< implementation detail (basis, matrices of one phase), defined in the .cpp
  const Phase& phase(ModalPhase p) const;

 private:
  double thrust_at(const ModalInputs& in, double t_s) const;
  double shape_of(const Phase& ph, int k, double x, int deriv) const;
  void place_quadrature();
  std::shared_ptr<const Phase> build_phase(ModalPhase kind) const;
  void sample_shapes(Phase& ph) const;
  void assemble_matrices(Phase& ph) const;

  Beam beam_;
  double thrust_N_;
  double spin_rad_s_;
  int n_;
  MassProperties mass_;
  std::vector<double> x_nodes_, w_nodes_, mu_nodes_, ei_nodes_, axial_nodes_;  // quadrature
  std::shared_ptr<const Phase> guidance_, free_;
};

}  // namespace lever
