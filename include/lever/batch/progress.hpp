#pragma once
// Progress of a long run on standard error: a redrawn bar with rate and time left on a
// terminal, plain periodic lines otherwise (logs, batch systems), nothing when disabled.
// Not thread-safe: one thread (the batch's main loop) calls it.

#include <chrono>
#include <cstddef>
#include <deque>
#include <iosfwd>
#include <string>
#include <string_view>
#include <utility>

namespace lever {

class Progress {
 public:
  enum class Style { kBar, kLines, kNone };

  /// `label` starts each plain line ("lever-fit batch"); `interval_s` is the period of
  /// plain lines (the bar is redrawn at most ten times a second).
  Progress(std::ostream& out, Style style, std::size_t total, std::string label, double interval_s);

  /// `done` flights out of total so far, of which `processed` were worked on by this run
  /// (the rate counts those) and `failed` failed. Prints when it is time to.
  void update(std::size_t done, std::size_t processed, std::size_t failed);

  /// Print a whole line (an error, a warning) without tearing the bar.
  void message(std::string_view line);

  /// Remove the bar (the caller prints its summary line next).
  void finish();

  /// "1:02:03", "2:03", "5 s".
  static std::string format_duration(double seconds);

  /// The rendered bar or line for the given counts (exposed for tests).
  std::string render(std::size_t done, std::size_t failed, double rate, double elapsed_s) const;

 private:
  using Clock = std::chrono::steady_clock;
  double rate(Clock::time_point now, std::size_t processed);

  std::ostream& out_;
  Style style_;
  std::size_t total_;
  std::string label_;
  double interval_s_;
  Clock::time_point start_;
  Clock::time_point last_print_;
  bool bar_shown_ = false;
  bool printed_once_ = false;
  std::deque<std::pair<Clock::time_point, std::size_t>> window_;  // (time, processed) samples
};

}  // namespace lever
