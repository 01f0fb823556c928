// Before/after figure of `lever-fit diagnose` (PLplot, cairo devices).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>
#include <plplot.h>

#include "lever/report/plot_session.hpp"

#include "lever/report/diagnosis_report.hpp"

namespace lever {

namespace {
std::mutex g_diagnose_plot_mutex;  // PLplot keeps global state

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

void range_of(const std::vector<const std::vector<double>*>& vs, double& lo, double& hi) {
  lo = 1e300;
  hi = -1e300;
  for (const auto* v : vs)
    for (double x : *v) {
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
  const double pad = 0.06 * std::max(hi - lo, 1e-3);
  lo -= pad;
  hi += pad;
}

void points(const std::vector<double>& t, const std::vector<double>& v, PLINT colour, PLINT symbol) {
  plcol0(colour);
  plpoin(static_cast<PLINT>(t.size()), t.data(), v.data(), symbol);
}

void line(const std::vector<double>& t, const std::vector<double>& v, PLINT colour, PLINT style, double width) {
  plcol0(colour);
  pllsty(style);
  plwidth(width);
  plline(static_cast<PLINT>(t.size()), t.data(), v.data());
  pllsty(1);
  plwidth(1.0);
}
}  // namespace

void write_diagnosis_plot(const std::filesystem::path& path, const Rocket& rocket, const FitSamples& samples,
                          const DiagnoseResult& result) {
  const std::optional<PlotFormat> format = plot_format(path);  // the one name check (any case)
  if (!format) throw std::invalid_argument(fmt::format("{}: unsupported plot format", path.string()));
  const char* device = *format == PlotFormat::kPng ? "pngcairo" : "svgcairo";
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


  const std::filesystem::path tmp = path.parent_path() / fmt::format(".{}.tmp", path.filename().string());
  {
    std::lock_guard<std::mutex> lock(g_diagnose_plot_mutex);
    plsdev(device);
    plsfnam(tmp.c_str());
    plspage(0, 0, 1600, 1000, 0, 0);
    PLINT r[] = {255, 30, 40, 150, 200, 30};
    PLINT g[] = {255, 30, 90, 150, 40, 150};
    PLINT b[] = {255, 30, 190, 150, 40, 60};
    plscmap0(r, g, b, 6);  // 0 background, 1 ink, 2 data, 3 base, 4 final, 5 final residual
    plinit();
    pladv(0);
    plschr(0, 0.7);
    struct Panel {
      double x0, x1, y0, y1;
    };
    const Panel panels[4] = {{0.07, 0.48, 0.42, 0.93}, {0.56, 0.97, 0.42, 0.93}, {0.07, 0.48, 0.08, 0.33},
                             {0.56, 0.97, 0.08, 0.33}};
    for (int ch = 0; ch < 2; ++ch) {
      const std::vector<double>& t = ch == 0 ? tp : ty;
      const std::vector<double>& data = ch == 0 ? samples.pitch.value_mrad : samples.yaw.value_mrad;
      const std::vector<double>& mb = ch == 0 ? cb.pitch : cb.yaw;
      const std::vector<double>& mf = ch == 0 ? cf.pitch : cf.yaw;
      double lo, hi;
      range_of({&data, &mb, &mf}, lo, hi);
      const Panel& p = panels[ch];
      plvpor(p.x0, p.x1, p.y0, p.y1);
      plwind(t0 * 1e3, t1 * 1e3, lo, hi);
      plcol0(1);
      plbox("bcnstg", 0, 0, "bcnstvg", 0, 0);
      pllab("", ch == 0 ? "pitch #gH#dn#u [mrad]" : "yaw #gQ#dn#u [mrad]",
            ch == 0 ? "pitch: data, base (grey dashed), final (red)" : "yaw: data, base (grey dashed), final (red)");
      line(cb.t_ms, mb, 3, 2, 1.5);
      line(cf.t_ms, mf, 4, 1, 1.5);
      points(t, data, 2, 17);

      const std::vector<double>& rb = ch == 0 ? base.pitch_residual_mrad : base.yaw_residual_mrad;
      const std::vector<double>& rf = ch == 0 ? last.pitch_residual_mrad : last.yaw_residual_mrad;
      range_of({&rb, &rf}, lo, hi);
      const Panel& q = panels[2 + ch];
      plvpor(q.x0, q.x1, q.y0, q.y1);
      plwind(t0 * 1e3, t1 * 1e3, lo, hi);
      plcol0(1);
      plbox("bcnstg", 0, 0, "bcnstvg", 0, 0);
      pllab("time after EOG [ms]", "residual [mrad]",
            fmt::format("residuals rms: base {:.3f} (grey), final {:.3f} mrad (green)",
                        ch == 0 ? base.pitch_rms_mrad : base.yaw_rms_mrad, ch == 0 ? last.pitch_rms_mrad : last.yaw_rms_mrad)
                .c_str());
      points(t, rb, 3, 4);
      points(ch == 0 ? tp_final : ty_final, rf, 5, 17);
    }
    plend();
  }
  std::error_code ec;
  if (!std::filesystem::exists(tmp, ec) || std::filesystem::file_size(tmp, ec) == 0)
    throw std::runtime_error(fmt::format("{}: the plot could not be written", path.string()));
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw std::runtime_error(fmt::format("{}: cannot write plot: {}", path.string(), ec.message()));
}

}  // namespace lever
