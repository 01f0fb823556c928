// The one PLplot session (plot_session.hpp).
#include "lever/report/plot_session.hpp"

#include <dlfcn.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

#include <fmt/format.h>

#include "lever/io/atomic_file.hpp"
#include "lever/io/file.hpp"
#include "plplot_api.hpp"

#ifndef LEVER_PLPLOT_SONAME
#error "LEVER_PLPLOT_SONAME (the PLplot library to dlopen) is set by CMakeLists.txt"
#endif

#if defined(__SANITIZE_ADDRESS__)
// LeakSanitizer: fontconfig, which cairo uses for the text, keeps process-lifetime caches that
// it never frees. They are not leaks of this program; without this every sanitized run that
// draws a figure would fail at exit.
extern "C" const char* __lsan_default_suppressions() { return "leak:libfontconfig.so\n"; }
#endif

namespace lever {

namespace {

std::mutex g_plplot_mutex;  // PLplot is not thread-safe: one figure at a time, process-wide

void swallow_abort(PLCHAR_VECTOR) {}

const char* device_of(PlotFormat format) { return format == PlotFormat::kPng ? "pngcairo" : "svgcairo"; }

/// dlopen PLplot and look up every function of the table; the handle stays open until exit
/// (PLplot's drivers, loaded by ltdl, point into it).
PlplotApi load_plplot() {
  void* handle = ::dlopen(LEVER_PLPLOT_SONAME, RTLD_NOW | RTLD_LOCAL);
  if (handle == nullptr) {
    const char* why = ::dlerror();
    throw std::runtime_error(fmt::format("cannot load PLplot ({}): {}", LEVER_PLPLOT_SONAME, why ? why : "unknown error"));
  }
  PlplotApi api;
#define LEVER_PLPLOT_LOOKUP(name, symbol)                                                                    \
  api.name = reinterpret_cast<decltype(api.name)>(::dlsym(handle, symbol));                                  \
  if (api.name == nullptr) {                                                                                 \
    throw std::runtime_error(fmt::format("cannot load PLplot ({}): no function {}", LEVER_PLPLOT_SONAME, symbol)); \
  }
  LEVER_PLPLOT_FUNCTIONS(LEVER_PLPLOT_LOOKUP)
#undef LEVER_PLPLOT_LOOKUP
  return api;
}

bool device_available(const PlplotApi& pl, const std::string& dev) {
  int n = 64;
  std::vector<PLCHAR_VECTOR> m(static_cast<std::size_t>(n)), d(static_cast<std::size_t>(n));
  PLCHAR_VECTOR* menu = m.data();
  PLCHAR_VECTOR* names = d.data();
  pl.plgDevs(&menu, &names, &n);
  for (int i = 0; i < n; ++i) {
    if (names[i] != nullptr && dev == names[i]) return true;
  }
  return false;
}

}  // namespace

const PlplotApi& plplot() {
  static const PlplotApi api = load_plplot();  // thread-safe; a failed load is retried next call
  return api;
}

std::optional<PlotFormat> plot_format(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".png") return PlotFormat::kPng;
  if (ext == ".svg") return PlotFormat::kSvg;
  return std::nullopt;
}

bool plot_format_supported(const std::filesystem::path& path) { return plot_format(path).has_value(); }

void check_plot_name(const std::filesystem::path& path) {
  if (!plot_format(path)) {
    throw std::invalid_argument(fmt::format("{}: unsupported format (use a .png or .svg file name)", path.string()));
  }
}

PlotSession::PlotSession(const std::filesystem::path& path, int width_px, int height_px,
                         std::span<const PlotColour> palette)
    : path_(path) {
  check_plot_name(path);
  const std::string dev = device_of(*plot_format(path));
  tmp_ = temporary_path_for(path);
  // Check that the destination is writable before PLplot (which exits on open errors) sees it.
  if (!Fd(::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644)))
    throw std::runtime_error(fmt::format("{}: cannot write the plot file", path.string()));
  try {
    pl_ = &plplot();
  } catch (const std::exception& e) {
    ::unlink(tmp_.c_str());
    throw std::runtime_error(fmt::format("{}: {}", path.string(), e.what()));
  }
  const PlplotApi& pl = *pl_;
  lock_ = std::unique_lock<std::mutex>(g_plplot_mutex);
  if (!device_available(pl, dev)) {
    ::unlink(tmp_.c_str());
    throw std::runtime_error(fmt::format("{}: the PLplot driver '{}' is not installed", path.string(), dev));
  }
  PLINT previous = 0;
  pl.plgstrm(&previous);
  PLINT stream = 0;
  pl.plmkstrm(&stream);
  previous_stream_ = previous;
  stream_ = stream;
  open_ = true;
  pl.plsabort(swallow_abort);
  pl.plsdev(dev.c_str());
  pl.plsfnam(tmp_.string().c_str());
  pl.plspage(0.0, 0.0, width_px, height_px, 0, 0);
  pl.plsetopt("drvopt", "text_clipping=1");
  std::vector<PLINT> r, g, b;
  for (const PlotColour& c : palette) {
    r.push_back(c.r);
    g.push_back(c.g);
    b.push_back(c.b);
  }
  if (!palette.empty()) pl.plscmap0(r.data(), g.data(), b.data(), static_cast<PLINT>(palette.size()));
  pl.plinit();
  pl.pladv(0);
}

void PlotSession::end_stream() noexcept {
  if (!open_) return;
  const PlplotApi& pl = *pl_;
  pl.plend1();
  if (previous_stream_ != stream_) pl.plsstrm(previous_stream_);
  open_ = false;
}

void PlotSession::finish() {
  end_stream();
  std::error_code ec;
  const auto size = std::filesystem::file_size(tmp_, ec);
  if (ec || size == 0) {
    ::unlink(tmp_.c_str());
    throw std::runtime_error(fmt::format("{}: the plot could not be written", path_.string()));
  }
  commit_temporary_file(tmp_, path_);
  tmp_.clear();
}

PlotSession::~PlotSession() {
  end_stream();
  if (!tmp_.empty()) ::unlink(tmp_.c_str());
}

}  // namespace lever
