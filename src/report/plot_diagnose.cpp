// Before/after figure of `lever-fit diagnose`, drawn in the one PlotSession (plot_session.hpp).
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <initializer_list>
#include <vector>

#include "lever/report/diagnosis_report.hpp"
#include "lever/report/plot_session.hpp"
#include "plot_draw.hpp"
#include "plplot_api.hpp"

namespace lever {

namespace {

struct Curves {
  std::vector<double> t_ms, pitch, yaw;
};

Curves model_curves(const Rocket& rocket, const ExtendedFit& fit, double t0_s, double t1_s) {
  Curves c;
  std::vector<double> t_s;
  const int n = 1500;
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

// cmap0: 0 background, 1 ink, 2 data, 3 base, 4 final, 5 final residual.
constexpr std::array<PlotColour, 6> kPalette = {
    {{255, 255, 255}, {30, 30, 30}, {40, 90, 190}, {150, 150, 150}, {200, 40, 40}, {30, 150, 60}}};

plot::Range padded(std::initializer_list<const std::vector<double>*> series) {
  // 6% of the span on each side, at least 6e-5 mrad (a flat residual still gets an axis).
  return plot::data_range(series, 0.06, 0.06e-3);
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
  auto ms = [&](const ChannelSamples& ch) {
    std::vector<double> t;
    for (double x : ch.t_s) t.push_back(x * 1e3);
    return t;
  };
  const std::vector<double> tp = ms(samples.pitch), ty = ms(samples.yaw);
  // The final model may have left outliers out (docs/diagnose.md §12).
  const std::vector<double> tp_final = ms(result.samples_used.pitch), ty_final = ms(result.samples_used.yaw);

  PlotSession session(path, 1600, 1000, kPalette);
  const PlplotApi& pl = session.pl();
  pl.plschr(0, 0.7);
  const plot::Viewport panels[4] = {
      {0.07, 0.48, 0.42, 0.93}, {0.56, 0.97, 0.42, 0.93}, {0.07, 0.48, 0.08, 0.33}, {0.56, 0.97, 0.08, 0.33}};
  for (int ch = 0; ch < 2; ++ch) {
    const std::vector<double>& t = ch == 0 ? tp : ty;
    const std::vector<double>& data = ch == 0 ? samples.pitch.value_mrad : samples.yaw.value_mrad;
    const std::vector<double>& mb = ch == 0 ? cb.pitch : cb.yaw;
    const std::vector<double>& mf = ch == 0 ? cf.pitch : cf.yaw;
    const plot::Range x{t0 * 1e3, t1 * 1e3};
    plot::axes(pl, panels[ch], x, padded({&data, &mb, &mf}), "bcnstg", "bcnstvg", 1);
    pl.pllab("", ch == 0 ? "pitch #gH#dn#u [mrad]" : "yaw #gQ#dn#u [mrad]",
             ch == 0 ? "pitch: data, base (grey dashed), final (red)" : "yaw: data, base (grey dashed), final (red)");
    plot::series_line(pl, cb.t_ms, mb, 3, 2, 1.5);
    plot::series_line(pl, cf.t_ms, mf, 4, 1, 1.5);
    plot::series_points(pl, t, data, 2, 17);

    const std::vector<double>& rb = ch == 0 ? base.pitch_residual_mrad : base.yaw_residual_mrad;
    const std::vector<double>& rf = ch == 0 ? last.pitch_residual_mrad : last.yaw_residual_mrad;
    plot::axes(pl, panels[2 + ch], x, padded({&rb, &rf}), "bcnstg", "bcnstvg", 1);
    pl.pllab("time after EOG [ms]", "residual [mrad]",
             fmt::format("residuals rms: base {:.3f} (grey), final {:.3f} mrad (green)",
                         ch == 0 ? base.pitch_rms_mrad : base.yaw_rms_mrad,
                         ch == 0 ? last.pitch_rms_mrad : last.yaw_rms_mrad)
                 .c_str());
    plot::series_points(pl, t, rb, 3, 4);
    plot::series_points(pl, ch == 0 ? tp_final : ty_final, rf, 5, 17);
  }
  session.finish();
}

}  // namespace lever
