// lever-sim: simulate a free flight after end-of-guidance and write lever-csv v1.
// Argument parsing only; the work is lever::simulate_flight (src/sim/simulate.cpp).
#include <cmath>
#include <iostream>
#include <sstream>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "lever/app/cli_args.hpp"
#include "lever/io/atomic_file.hpp"
#include "lever/error_status.hpp"
#include "lever/errors.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/sim/simulate.hpp"

namespace {

/// The flags, as given.
struct SimFlags {
  std::string rocket_arg, output, model_name = "closed-form", flight = "simulated";
  double pitch0 = 0, yaw0 = 0, pitch_rate0 = 0, yaw_rate0 = 0, alpha_y = 0, alpha_z = 0;
  double t_end_ms = 250.0, dt_ms = 1.0, noise_mrad = 0.0;
  std::uint64_t seed = 1;
  double guidance_ms = 69.7, mode1_mm = 0.0;
  std::string beam_file;
  lever::HiddenEffects hidden;
  std::vector<double> bias_mrad, launcher_mrad_s, gains, outliers;
  double channel_delay_ms = 0.0;
  std::vector<CLI::Option*> modal_flags;
};

// One add_option per flag; long because there are many flags, not because it does much.
void add_flags(CLI::App& app, SimFlags& f) {
  app.add_option("--rocket", f.rocket_arg, "rocket preset (gem7, gem8) or rocket TOML file")->required();
  app.add_option("--pitch0-mrad", f.pitch0, "nose pitch Theta_n0 at EOG [mrad]");
  app.add_option("--yaw0-mrad", f.yaw0, "nose yaw Psi_n0 at EOG [mrad]");
  app.add_option("--pitch-rate0-mrad-s", f.pitch_rate0, "nose pitch rate dTheta_n0 at EOG [mrad/s]");
  app.add_option("--yaw-rate0-mrad-s", f.yaw_rate0, "nose yaw rate dPsi_n0 at EOG [mrad/s]");
  app.add_option("--alpha-y-mrad", f.alpha_y, "thrust misalignment alpha_y [mrad]");
  app.add_option("--alpha-z-mrad", f.alpha_z, "thrust misalignment alpha_z [mrad]");
  app.add_option("--t-end-ms", f.t_end_ms, "end of the record [ms after EOG]")->capture_default_str();
  app.add_option("--dt-ms", f.dt_ms, "sample interval [ms]")->capture_default_str();
  app.add_option("--model", f.model_name,
                 "closed-form (linear two-body), nonlinear (two rigid bodies) or modal (slender beam from the "
                 "launcher through EOG, docs/modal-model.md)")
      ->check(CLI::IsMember({"closed-form", "nonlinear", "modal"}))
      ->capture_default_str();
  f.modal_flags = {
      app.add_option("--guidance-ms", f.guidance_ms, "modal: time on the launcher before EOG [ms]")->capture_default_str(),
      app.add_option("--mode1-amplitude-mm", f.mode1_mm,
                     "modal: first guidance bending mode excited in the vertical plane at the start of guidance, "
                     "largest deflection [mm]"),
      app.add_option("--beam", f.beam_file, "modal: beam v1 TOML (default: the equivalent beam of --rocket)")};
  // Hidden effects (docs/diagnose.md): put into the truth, not marked in the file.
  app.add_option("--sensor-bias-mrad", f.bias_mrad, "hidden: offsets P,Y added to pitch and yaw [mrad]")
      ->delimiter(',')
      ->expected(2);
  app.add_option("--spin-accel-rad-s2", f.hidden.spin_accel_rad_s2,
                 "hidden: spin acceleration from a spin torque T_A = I_A A [rad/s^2]");
  app.add_option("--stiffness-factor", f.hidden.stiffness_factor, "hidden: true joint stiffness / file's [1]");
  app.add_option("--damping-factor", f.hidden.damping_factor, "hidden: true joint damping / file's [1]");
  app.add_option("--launcher-rate-mrad-s", f.launcher_mrad_s,
                 "hidden: extra rigid-body rate Y,Z of the whole rocket at EOG [mrad/s]")
      ->delimiter(',')
      ->expected(2);
  app.add_option("--imbalance-rad", f.hidden.imbalance_rad, "hidden: tilt of the forward body's principal axes [rad]");
  app.add_option("--imbalance-phase-rad", f.hidden.imbalance_phase_rad,
                 "hidden: direction of that tilt in body-2 axes, 0 = about y2 [rad]");
  app.add_option("--aero-k", f.hidden.aero_k,
                 "hidden: static aero moment K t^2 x angle of attack on the rigid body [N m/(rad s^2)]");
  app.add_option("--eog-offset-ms", f.hidden.eog_offset_ms,
                 "hidden: the true EOG happened this long before the file's t = 0 [ms]");
  // The instrument (docs/diagnose.md §9-§12).
  app.add_option("--clock-scale", f.hidden.clock_scale,
                 "hidden: the lever's clock error e, true time = (1 + e) x file time [1]");
  app.add_option("--channel-gain", f.gains, "hidden: scale factors P,Y of the pitch and yaw channels [1]")
      ->delimiter(',')
      ->expected(2);
  app.add_option("--axis-skew-mrad", f.hidden.axis_skew_mrad,
                 "hidden: the lever's axes are 90 deg minus this apart [mrad]");
  app.add_option("--channel-delay-ms", f.channel_delay_ms,
                 "hidden: the yaw channel's time tags late by this against the pitch's (negative: the pitch's) [ms]");
  app.add_option("--outliers", f.outliers, "hidden: N,SIZE: N isolated samples displaced by +-SIZE [mrad]")
      ->delimiter(',')
      ->expected(2);
  app.add_option("--noise-mrad", f.noise_mrad, "standard deviation of Gaussian noise per sample [mrad]");
  app.add_option("--seed", f.seed, "noise seed")->capture_default_str();
  app.add_option("--flight", f.flight, "flight label for the `# flight:` line")->capture_default_str();
  app.add_option("-o,--output", f.output, "output file (default: standard output)");
}

/// The flags as the library's request; UsageError for flag combinations that make no sense.
lever::SimRequest request_from(const SimFlags& f) {
  lever::HiddenEffects hidden = f.hidden;
  lever::SimRequest request;
  request.rocket = lever::resolve_rocket(f.rocket_arg);
  request.rocket_ref = f.rocket_arg;
  request.flight = f.flight;
  request.truth << f.pitch0 * 1e-3, f.yaw0 * 1e-3, f.pitch_rate0 * 1e-3, f.yaw_rate0 * 1e-3, f.alpha_y * 1e-3,
      f.alpha_z * 1e-3;
  request.t_end_ms = f.t_end_ms;
  request.dt_ms = f.dt_ms;
  request.model = f.model_name == "nonlinear" ? lever::SimModel::kNonlinear : lever::SimModel::kClosedForm;
  if (f.model_name == "modal") request.model = lever::SimModel::kModal;
  for (const CLI::Option* o : f.modal_flags) {
    if (o->count() > 0 && request.model != lever::SimModel::kModal)
      throw lever::UsageError(fmt::format("{} needs --model modal", o->get_name()));
  }
  request.guidance_ms = f.guidance_ms;
  request.mode1_amplitude_mm = f.mode1_mm;
  request.beam_file = f.beam_file;
  if (f.bias_mrad.size() == 2) hidden.sensor_bias_mrad = {f.bias_mrad[0], f.bias_mrad[1]};
  if (f.launcher_mrad_s.size() == 2) hidden.launcher_rate_mrad_s = {f.launcher_mrad_s[0], f.launcher_mrad_s[1]};
  if (f.gains.size() == 2) hidden.channel_gain = {f.gains[0], f.gains[1]};
  if (f.outliers.size() == 2) {
    if (f.outliers[0] < 0 || f.outliers[0] != std::floor(f.outliers[0]) || f.outliers[0] > 1e6)
      throw lever::UsageError(fmt::format("--outliers: the count must be a whole number >= 0 (got {})", f.outliers[0]));
    hidden.outlier_count = static_cast<int>(f.outliers[0]);
    hidden.outlier_mrad = f.outliers[1];
  }
  if (f.channel_delay_ms != 0.0) hidden.catalog.set("channel_delay_ms", f.channel_delay_ms);
  request.hidden = hidden;
  request.noise_mrad = f.noise_mrad;
  request.seed = f.seed;
  return request;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "lever-sim: simulate the nose pitch and yaw of a spinning rocket after end-of-guidance\n"
      "(two-body model) and write them as lever-csv v1. Angles in mrad, rates in mrad/s,\n"
      "times in ms after EOG. Every flag but --rocket (and --guidance-ms) defaults to zero."};
  SimFlags f;
  add_flags(app, f);
  if (const auto status = lever::parse_arguments(app, argc, argv, std::cout, std::cerr, "lever-sim", {}, "lever-sim"))
    return *status;

  try {
    const lever::LeverRecord record = lever::simulate_flight(request_from(f));
    std::ostringstream text;
    lever::write_lever_csv(text, record);
    if (f.output.empty()) {
      std::cout << text.str();
    } else {
      lever::write_file_atomically(f.output, text.str());
    }
  } catch (...) {
    // The one error map (lever/error_status.hpp): bad rocket files 3, bad requests 2.
    const lever::ErrorExit e = lever::classify_current_exception();
    std::cerr << "lever-sim: " << e.message << '\n';
    return e.status;
  }
  return lever::kExitOk;
}
