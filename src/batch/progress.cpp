// Progress bar and plain progress lines (progress.hpp).
#include "lever/batch/progress.hpp"

#include <algorithm>
#include <cmath>
#include <ostream>

#include <fmt/format.h>

namespace lever {

Progress::Progress(std::ostream& out, Style style, std::size_t total, std::string label, double interval_s)
    : out_(out),
      style_(style),
      total_(total),
      label_(std::move(label)),
      interval_s_(std::max(interval_s, 0.1)),
      start_(Clock::now()),
      last_print_(start_) {}

std::string Progress::format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0.0) return "?";
  if (seconds < 60.0) return fmt::format("{:.0f} s", std::ceil(seconds));
  const auto s = static_cast<long long>(std::llround(seconds));
  if (s < 3600) return fmt::format("{}:{:02}", s / 60, s % 60);
  return fmt::format("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60);
}

double Progress::rate(Clock::time_point now, std::size_t processed) {
  // Rate over the last ten seconds (the whole run while it is shorter).
  window_.emplace_back(now, processed);
  while (window_.size() > 2 && std::chrono::duration<double>(now - window_.front().first).count() > 10.0) {
    window_.pop_front();
  }
  const double span = std::chrono::duration<double>(now - window_.front().first).count();
  if (span > 0.5) return static_cast<double>(processed - window_.front().second) / span;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  return elapsed > 0.0 ? static_cast<double>(processed) / elapsed : 0.0;
}

std::string Progress::render(std::size_t done, std::size_t failed, double rate, double elapsed_s) const {
  const double frac = total_ > 0 ? static_cast<double>(done) / static_cast<double>(total_) : 1.0;
  const std::size_t left = total_ > done ? total_ - done : 0;
  const std::string eta = left == 0 ? "0 s" : rate > 0.0 ? format_duration(static_cast<double>(left) / rate) : "?";
  const std::string fails = failed > 0 ? fmt::format(", {} failed", failed) : std::string();
  if (style_ == Style::kBar) {
    constexpr int kWidth = 28;
    const int full = std::clamp(static_cast<int>(frac * kWidth), 0, kWidth);
    return fmt::format("{:3.0f}% [{}{}] {}/{} flights, {:.0f}/s, {} left{}", 100.0 * frac, std::string(full, '#'),
                       std::string(kWidth - full, '.'), done, total_, rate, eta, fails);
  }
  return fmt::format("{}: {}/{} flights ({:.0f}%), {:.0f}/s, {} elapsed, about {} left{}", label_, done, total_,
                     100.0 * frac, rate, format_duration(elapsed_s), eta, fails);
}

void Progress::update(std::size_t done, std::size_t processed, std::size_t failed) {
  if (style_ == Style::kNone) return;
  const Clock::time_point now = Clock::now();
  const double since = std::chrono::duration<double>(now - last_print_).count();
  const double r = rate(now, processed);
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  if (style_ == Style::kBar) {
    if (since < 0.1 && printed_once_) return;
    out_ << '\r' << render(done, failed, r, elapsed) << "\x1b[K" << std::flush;
    bar_shown_ = true;
  } else {
    if (since < interval_s_) return;
    out_ << render(done, failed, r, elapsed) << '\n' << std::flush;
  }
  printed_once_ = true;
  last_print_ = now;
}

void Progress::message(std::string_view line) {
  if (bar_shown_) {
    out_ << "\r\x1b[K";
    bar_shown_ = false;
    printed_once_ = false;  // redraw at the next update
  }
  out_ << line << '\n';
  out_.flush();
}

void Progress::finish() {
  if (bar_shown_) out_ << "\r\x1b[K" << std::flush;
  bar_shown_ = false;
}

}  // namespace lever
