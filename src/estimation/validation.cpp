// The held-out prediction check (validation.hpp; docs/fitting.md §8).
#include "lever/estimation/validation.hpp"

#include <cmath>

namespace lever {

namespace {
void split_channel(const ChannelSamples& all, double after_s, ChannelSamples& before, ChannelSamples& after) {
  for (std::size_t i = 0; i < all.size(); ++i) {
    ChannelSamples& to = all.t_s[i] < after_s ? before : after;
    to.t_s.push_back(all.t_s[i]);
    to.time_ms.push_back(all.time_ms[i]);
    to.value_mrad.push_back(all.value_mrad[i]);
    to.line.push_back(i < all.line.size() ? all.line[i] : 0);
  }
}
}  // namespace

void split_samples(const FitSamples& all, double after_ms, FitSamples& fitted, FitSamples& held_out) {
  fitted = FitSamples{};
  held_out = FitSamples{};
  fitted.t_eog_ms = held_out.t_eog_ms = all.t_eog_ms;
  const double after_s = after_ms / 1000.0;
  split_channel(all.pitch, after_s, fitted.pitch, held_out.pitch);
  split_channel(all.yaw, after_s, fitted.yaw, held_out.yaw);
}

Validation validate_prediction(const TwoBodyModel& model, const Params& value, const Matrix6& covariance,
                               double pitch_noise_mrad, double yaw_noise_mrad, const FitSamples& held_out,
                               double after_ms) {
  Validation v;
  v.after_ms = after_ms;
  v.n = static_cast<int>(held_out.size());
  if (v.n == 0) return v;
  // The model is linear in its parameters: the prediction is H theta, its variance h' C h.
  const Eigen::MatrixXd H = stacked_influence(model, held_out);
  const auto n_pitch = static_cast<Eigen::Index>(held_out.pitch.size());
  double sum_e2 = 0.0, sum_noise2 = 0.0, sum_param2 = 0.0;
  for (Eigen::Index i = 0; i < H.rows(); ++i) {
    const bool pitch = i < n_pitch;
    const double data = pitch ? held_out.pitch.value_mrad[static_cast<std::size_t>(i)]
                              : held_out.yaw.value_mrad[static_cast<std::size_t>(i - n_pitch)];
    const Eigen::RowVectorXd h = H.row(i);
    const double e = data - h.dot(value);
    const double s = pitch ? pitch_noise_mrad : yaw_noise_mrad;
    sum_e2 += e * e;
    sum_noise2 += s * s;
    sum_param2 += h * covariance * h.transpose();
  }
  const double n = static_cast<double>(v.n);
  v.rms_mrad = std::sqrt(sum_e2 / n);
  v.noise_mrad = std::sqrt(sum_noise2 / n);
  v.ratio = v.noise_mrad > 0.0 ? v.rms_mrad / v.noise_mrad : INFINITY;
  v.expected_ratio = sum_noise2 > 0.0 ? std::sqrt((sum_noise2 + sum_param2) / sum_noise2) : INFINITY;
  return v;
}

}  // namespace lever
