#pragma once
// The held-out prediction check (docs/fitting.md §8): fit on the samples before a time after
// EOG, predict the rest with the fitted model, and compare the prediction's RMS with the noise
// (MATLAB's `compare` on validation data). A correct model predicts to the noise plus the
// propagated uncertainty of its parameters; an effect the model lacks that grows with time
// (a spin drift, an aerodynamic moment) makes the prediction fall behind the data.

#include "lever/estimation/fit.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

/// The prediction of the held-out samples against their noise.
struct Validation {
  double after_ms = 0.0;        ///< the samples with t - t_eog >= after_ms were held out
  int n = 0;                    ///< held-out samples, both channels
  double rms_mrad = 0.0;        ///< RMS of data minus prediction over them
  double noise_mrad = 0.0;      ///< RMS of the fit's channel noise over the same samples
  double ratio = 0.0;           ///< rms_mrad / noise_mrad
  /// The ratio a correct model shows on average: sqrt(mean(s_c^2 + h' C h) / mean(s_c^2)),
  /// the noise s_c of each sample's channel plus the variance h' C h that the estimate's
  /// covariance C propagates into the prediction h' theta.
  double expected_ratio = 1.0;
};

/// The samples of `all` split at after_ms after EOG: t - t_eog < after_ms to `fitted`, the
/// others to `held_out` (each channel in time order, t_eog kept).
void split_samples(const FitSamples& all, double after_ms, FitSamples& fitted, FitSamples& held_out);

/// The held-out samples predicted by the estimate `value` (display units) with covariance
/// `covariance` and the channels' noise (mrad). `held_out` must hold at least one sample.
Validation validate_prediction(const TwoBodyModel& model, const Params& value, const Matrix6& covariance,
                               double pitch_noise_mrad, double yaw_noise_mrad, const FitSamples& held_out,
                               double after_ms);

}  // namespace lever
