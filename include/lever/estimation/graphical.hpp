#pragma once
// The seed paper's first ("graphical") approach, made automatic (docs/fitting.md, "Graphical
// method"). An engineer reads a few numbers off the optical-lever plot: the nose angles and
// rates at end-of-guidance, the transverse rate of the mean motion with the bending
// oscillation averaged out, and its curvature. Here each reading is a linear functional of the
// data taken from fitted curves:
//
//   * the mean motion: a + b t + c t^2 per channel over the whole record (bending averaged out),
//     fitted together with the bending oscillation (the model's two bending modes at their
//     inertial frequencies, ~93 Hz for GEM 8) and the spin-synchronous wobble of the
//     misalignment (e^{i Omega1 t}) in the complex nose angle Theta_n + i Psi_n;
//   * the EOG nose angles and rates: the fitted curve (mean + oscillation) and its slope at EOG
//     (EogReading::kCurve, default), or the paper-style local straight line through the
//     first few milliseconds of each channel (EogReading::kLocalLine);
//   * the mean rate b and the mean angular acceleration 2 c of each channel.
//
// The six parameters follow from the eight readings through the closed-form model: applying
// the same reading operator to the influence functions gives the 8 x 6 map M from parameters
// to readings, and p = (M' C^-1 M)^-1 M' C^-1 r with C the readings' noise covariance. This is
// where the misalignment comes from (mainly the mean rate left over once the vibration-
// induced part C (dTheta_n0, dPsi_n0) is accounted for; in a spinning rocket the misalignment
// torque mostly averages out into a drift of the mean axis, and the curvature carries little).

#include <array>
#include <string>
#include <vector>

#include "lever/estimation/fit.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

enum class EogReading {
  kCurve,      ///< read the fitted mean + bending curve at EOG (default)
  kLocalLine,  ///< straight line through the first eog_window_ms of each channel
};

struct GraphicalOptions {
  EogReading eog_reading = EogReading::kCurve;
  double eog_window_ms = 20.0;  ///< kLocalLine: samples with t - t_eog <= this
  /// Parameters held at a value (display units), as FitOptions::fixed.
  std::array<std::optional<double>, kNumParams> fixed{};
};

/// One number read off the curves.
struct Reading {
  std::string name;   ///< e.g. "pitch_rate_eog"
  std::string unit;   ///< "mrad", "mrad/s", "mrad/s^2"
  double value = 0.0;
  double sigma = 0.0;  ///< noise-induced 1-sigma of the reading
};

struct GraphicalResult {
  Params value = Params::Zero();        ///< model-consistent parameters, display units
  Params sigma = Params::Zero();        ///< noise-induced 1-sigma (0 for fixed ones)
  Matrix6 covariance = Matrix6::Zero();
  std::array<bool, kNumParams> fixed{};
  std::vector<Reading> readings;        ///< the eight readings, in the order of docs/fitting.md
  double noise_mrad = 0.0;              ///< pooled noise estimate from the curve fit
  double curve_rms_mrad = 0.0;          ///< RMS of data minus fitted curve
  int n_samples = 0;
  int n_curve_terms = 0;                ///< columns of the curve fit
  EogReading eog_reading = EogReading::kCurve;
  std::vector<std::string> warnings;
};

/// The automatic graphical method. Throws FitError when the record is too short for the
/// curve fit (each channel needs 4 samples and the record more samples than curve terms) or
/// the readings do not determine the free parameters.
GraphicalResult graphical(const TwoBodyModel& model, const FitSamples& samples,
                          const GraphicalOptions& options = {});

}  // namespace lever
