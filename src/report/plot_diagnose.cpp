// Before/after figure of `lever-fit diagnose`, drawn in the one PlotSession (plot_session.hpp)
// in the style of the fit figure (plot_draw.hpp): the verdict in the header, data with the base
// and final models on top, the residuals of both, their autocorrelation with the white band,
// and the residual spectrum before and after with every unexplained line and every model
// frequency marked.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <initializer_list>
#include <numbers>
#include <string>
#include <vector>

#include "lever/estimation/residual_tests.hpp"
#include "lever/report/diagnosis_report.hpp"
#include "lever/report/plot_session.hpp"
#include "plot_draw.hpp"
#include "plplot_api.hpp"

namespace lever {

namespace {
using namespace plot;

/// At most this many lags in the autocorrelation panels (MATLAB's `resid` shows 25).
constexpr std::size_t kAcfLags = 40;

struct Curves {
  std::vector<double> t_ms, pitch, yaw;
};

Curves model_curves(const Rocket& rocket, const ExtendedFit& fit, double t0_s, double t1_s) {
  Curves c;
  std::vector<double> t_s;
  const int n = 800;  // finer than the panel's pixels
  for (int i = 0; i <= n; ++i) t_s.push_back(t0_s + (t1_s - t0_s) * i / n);
  const ExtendedModel model(rocket, fit.effects);
  Eigen::VectorXd p, y;
  model.predict(fit.theta, t_s, t_s, p, y);
  for (int i = 0; i <= n; ++i) {
    c.t_ms.push_back(t_s[static_cast<std::size_t>(i)] * 1e3);
    c.pitch.push_back(p(i));
    c.yaw.push_back(y(i));
  }
  return c;
}

Range padded(std::initializer_list<const std::vector<double>*> series) {
  // 6% of the span on each side, at least 6e-5 mrad (a flat residual still gets an axis).
  return data_range(series, 0.06, 0.06e-3);
}

/// The residual spectrum of both channels: the mean of their normalised Lomb-Scargle power on
/// the grid the diagnosis searches (docs/diagnose.md §S: 1/T .. min(400 Hz, Nyquist)).
struct Spectrum {
  std::vector<double> f_hz, base, final;
};

std::vector<double> grid_of(const FitSamples& s) {
  double T = 0.0, min_dt = 1e300;
  for (const ChannelSamples* ch : {&s.pitch, &s.yaw}) {
    if (ch->t_s.size() < 8) continue;
    T = std::max(T, ch->t_s.back() - ch->t_s.front());
    for (std::size_t i = 1; i < ch->t_s.size(); ++i) min_dt = std::min(min_dt, ch->t_s[i] - ch->t_s[i - 1]);
  }
  std::vector<double> f;
  if (!(T > 0.0) || !(min_dt > 0.0)) return f;
  const double f_lo = 1.0 / T, f_hi = std::min(400.0, 0.5 / min_dt);
  // Oversampled 5 times against the resolution 1/T, at most 800 frequencies (a figure).
  const int n = std::clamp(static_cast<int>(5.0 * (f_hi - f_lo) * T), 2, 800);
  for (int i = 0; i < n; ++i) f.push_back(f_lo + (f_hi - f_lo) * i / (n - 1));
  return f;
}

std::vector<double> mean_power(const FitSamples& s, const ExtendedFit& fit, const std::vector<double>& f) {
  std::vector<double> sum(f.size(), 0.0);
  int channels = 0;
  for (int c = 0; c < 2; ++c) {
    const ChannelSamples& ch = c == 0 ? s.pitch : s.yaw;
    const std::vector<double>& r = c == 0 ? fit.pitch_residual_mrad : fit.yaw_residual_mrad;
    if (ch.t_s.size() < 8 || r.size() != ch.t_s.size()) continue;
    const std::vector<double> p = residual_tests::lomb_scargle(ch.t_s, r, f);
    for (std::size_t i = 0; i < f.size(); ++i) sum[i] += p[i];
    ++channels;
  }
  if (channels > 0)
    for (double& v : sum) v /= channels;
  return sum;
}

/// The frequencies of the base model a residual line is compared with: each mode seen from the
/// ground and, for bending, in body axes, the spin and twice the spin.
std::vector<std::pair<std::string, double>> model_lines(const Rocket& rocket) {
  std::vector<std::pair<std::string, double>> out;
  const TwoBodyModel& model = *shared_two_body_model(rocket);
  for (const Mode& m : model.modes()) {
    out.emplace_back(m.kind == "precession" ? "precession" : "bending", m.inertial_frequency_hz);
    if (m.kind != "precession") out.emplace_back("bending (body)", m.body_frequency_hz);
  }
  const double spin_hz = rocket.spin_rate_rad_s / (2.0 * std::numbers::pi);
  out.emplace_back("spin", spin_hz);
  out.emplace_back("2 x spin", 2.0 * spin_hz);
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
  return out;
}

void draw_spectrum(const PlplotApi& pl, const Viewport& v, const Spectrum& sp, const Rocket& rocket,
                   const DiagnoseResult& result) {
  if (sp.f_hz.size() < 2) return;
  const Range x{sp.f_hz.front(), sp.f_hz.back()};
  Range y = data_range({&sp.base, &sp.final}, 0.0, 0.0);
  y = {0.0, y.hi * 1.18 + 1e-12};
  frame(pl, v, x, y, true);
  pl.plmtex("l", 4.2, 0.5, 0.5, "residual power");
  pl.plmtex("b", 2.8, 0.5, 0.5, "frequency (Hz)");
  pl.plschr(0.0, 0.55);
  double last_label = -1e300;  // lines closer than 3% of the axis share the first one's label
  for (const auto& [name, hz] : model_lines(rocket)) {
    if (hz < x.lo || hz > x.hi) continue;
    vline(pl, hz, y, kModelLine, 3, 0.8);
    if (hz - last_label < 0.03 * (x.hi - x.lo)) continue;
    last_label = hz;
    pl.plcol0(kModelLine);
    pl.plptex(hz, y.hi * 0.97, 0.0, -1.0, 0.0, fmt::format(" {} {:.1f} Hz", name, hz).c_str());
  }
  if (result.verdict == Verdict::kUnexplained) {
    for (const LeftoverLine& l : result.unexplained.lines) {
      vline(pl, l.frequency_hz, y, kLeftover, 2, 1.6);
      pl.plcol0(kLeftover);
      pl.plptex(l.frequency_hz, y.hi * 0.9, 1.0, 0.0, 0.0,
                fmt::format("  unexplained {:.1f} Hz", l.frequency_hz).c_str());
    }
  }
  pl.plschr(0.0, kTextScale);
  series_line(pl, sp.f_hz, sp.base, kBase, 1, 1.2);
  series_line(pl, sp.f_hz, sp.final, kResidual, 1, 1.4);
  pl.plcol0(kInk);
  pl.plschr(0.0, 0.55);
  pl.plmtex("t", 0.6, 1.0, 1.0, "normalised Lomb-Scargle power, mean of pitch and yaw: base (grey), final (blue)");
  pl.plschr(0.0, kTextScale);
}

std::vector<double> ms_of(const ChannelSamples& ch) {
  std::vector<double> t;
  t.reserve(ch.t_s.size());
  for (double x : ch.t_s) t.push_back(x * 1e3);
  return t;
}

}  // namespace

void write_diagnosis_plot(const std::filesystem::path& path, const Rocket& rocket, const FitSamples& samples,
                          const DiagnoseResult& result) {
  check_plot_name(path);  // the one name check (any case), before the curves are computed
  const ExtendedFit& base = result.steps.front().fit;
  const ExtendedFit& last = result.final_step().fit;

  double t0 = 1e300, t1 = -1e300;
  for (const auto* ch : {&samples.pitch, &samples.yaw})
    if (!ch->t_s.empty()) {
      t0 = std::min(t0, ch->t_s.front());
      t1 = std::max(t1, ch->t_s.back());
    }
  const Curves cb = model_curves(rocket, base, t0, t1), cf = model_curves(rocket, last, t0, t1);
  const std::vector<double> tp = ms_of(samples.pitch), ty = ms_of(samples.yaw);
  // The final model may have left outliers out (docs/diagnose.md §12).
  const std::vector<double> tp_final = ms_of(result.samples_used.pitch), ty_final = ms_of(result.samples_used.yaw);
  Spectrum sp;
  sp.f_hz = grid_of(samples);
  sp.base = mean_power(samples, base, sp.f_hz);
  sp.final = mean_power(result.samples_used, last, sp.f_hz);

  PlotSession session(path, 1600, 1000, kStylePalette);
  const PlplotApi& pl = session.pl();
  pl.plfont(1);
  const std::string title = fmt::format("lever-fit diagnose — {} — {} samples", rocket.name, base.n);
  const std::string rates = fmt::format(
      "residual rms pitch {:.3f} → {:.3f} mrad, yaw {:.3f} → {:.3f} mrad;  mallaunch rate at EOG |#gw| = {:.1f} ± "
      "{:.1f} mrad/s",
      base.pitch_rms_mrad, last.pitch_rms_mrad, base.yaw_rms_mrad, last.yaw_rms_mrad, result.headline.total_rate_mrad_s,
      result.headline.total_sigma_mrad_s);
  std::string verdict = "Verdict: " + verdict_sentence(result);
  if (verdict.size() > 140) verdict = verdict.substr(0, 137) + "...";  // the page width; the page has it whole
  header(pl, title, {verdict, rates}, 0.865);
  const SampleLook look = sample_look(std::max(tp.size(), ty.size()));
  const Viewport panels[6] = {{0.075, 0.485, 0.63, 0.80}, {0.575, 0.985, 0.63, 0.80}, {0.075, 0.485, 0.46, 0.58},
                              {0.575, 0.985, 0.46, 0.58}, {0.075, 0.485, 0.27, 0.38}, {0.575, 0.985, 0.27, 0.38}};
  const Range x{t0 * 1e3, t1 * 1e3};
  for (int ch = 0; ch < 2; ++ch) {
    const std::vector<double>& t = ch == 0 ? tp : ty;
    const std::vector<double>& data = ch == 0 ? samples.pitch.value_mrad : samples.yaw.value_mrad;
    const std::vector<double>& mb = ch == 0 ? cb.pitch : cb.yaw;
    const std::vector<double>& mf = ch == 0 ? cf.pitch : cf.yaw;
    frame(pl, panels[ch], x, padded({&data, &mb, &mf}), false);
    pl.plmtex("l", 4.2, 0.5, 0.5, ch == 0 ? "pitch #gH#dn#u (mrad)" : "yaw #gQ#dn#u (mrad)");
    pl.plschr(0.0, 0.8);
    pl.plmtex("t", 0.7, 0.0, 0.0, ch == 0 ? "Pitch" : "Yaw");
    pl.plschr(0.0, kTextScale);
    plot::samples(pl, t, data, kData, look);
    // Solid, not dashed: PLplot dashes a curve in short strokes, each a path of the SVG.
    series_line(pl, cb.t_ms, mb, kBase, 1, 2.0);
    series_line(pl, cf.t_ms, mf, kModel, 1, 2.2);

    const std::vector<double>& rb = ch == 0 ? base.pitch_residual_mrad : base.yaw_residual_mrad;
    const std::vector<double>& rf = ch == 0 ? last.pitch_residual_mrad : last.yaw_residual_mrad;
    frame(pl, panels[2 + ch], x, padded({&rb, &rf}), true);
    pl.plmtex("l", 4.2, 0.5, 0.5, "residual (mrad)");
    pl.plmtex("b", 2.8, 0.5, 0.5, "time after end-of-guidance (ms)");
    pl.plschr(0.0, 0.55);
    pl.plmtex("t", 0.6, 1.0, 1.0,
              fmt::format("residual rms: base {:.3f} (grey), final {:.3f} mrad (blue)",
                          ch == 0 ? base.pitch_rms_mrad : base.yaw_rms_mrad,
                          ch == 0 ? last.pitch_rms_mrad : last.yaw_rms_mrad)
                  .c_str());
    pl.plschr(0.0, kTextScale);
    plot::samples(pl, t, rb, kBase, look);
    plot::samples(pl, ch == 0 ? tp_final : ty_final, rf, kResidual, look);

    const stats::AutocorrelationBand& ab = ch == 0 ? result.base_diagnostics.acf_pitch : result.base_diagnostics.acf_yaw;
    const stats::AutocorrelationBand& af = ch == 0 ? result.final_diagnostics.acf_pitch : result.final_diagnostics.acf_yaw;
    if (af.rho.size() < 2) continue;
    acf_panel(pl, panels[4 + ch], {{&ab.rho, ab.band, kBase}, {&af.rho, af.band, kResidual}}, kAcfLags);
    pl.plschr(0.0, 0.55);
    pl.plmtex("t", 0.6, 1.0, 1.0,
              fmt::format("autocorrelation: base (grey), final (blue); 95% white band ±{:.3f}", af.band)
                  .c_str());
    pl.plschr(0.0, kTextScale);
  }
  draw_spectrum(pl, {0.075, 0.985, 0.06, 0.19}, sp, rocket, result);
  legend(pl,
         {{"data", kData, !look.line, 1, 0.5},
          {"base model", kBase},
          {"final model", kModel},
          {"unexplained line", kLeftover, false, 2, 1.6},
          {"model frequency", kModelLine, false, 3, 0.8}},
         0.895);
  session.finish();
}

}  // namespace lever
