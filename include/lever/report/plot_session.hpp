#pragma once
// The one PLplot session of the program. PLplot keeps global state and is not thread-safe,
// so every figure of every tool (lever-fit --plot, diagnose --plot, batch --summary-plot,
// plan) is drawn inside a PlotSession: one process-wide mutex, a fresh PLplot stream
// (plmkstrm ... plend1, the previous stream restored), output to a temporary file renamed
// into place only when the figure is complete (io/atomic_file), PLplot's abort handler
// silenced (the tools print their own one-line errors). The file name check
// (.png/.svg, any case) is plot_format / check_plot_name, used by every --plot flag.

#include <array>
#include <filesystem>
#include <mutex>
#include <optional>
#include <span>

namespace lever {

struct PlplotApi;  // src/report/plplot_api.hpp: PLplot is loaded on the first session

enum class PlotFormat { kPng, kSvg };

/// The format of a figure file by its extension, case-insensitively (X.png, X.PNG, X.Svg);
/// nullopt for anything else.
std::optional<PlotFormat> plot_format(const std::filesystem::path& path);

/// True when plot_format knows the extension.
bool plot_format_supported(const std::filesystem::path& path);

/// Throws std::invalid_argument "PATH: unsupported format (use a .png or .svg file name)"
/// unless plot_format knows the extension. Front ends prefix the flag name.
void check_plot_name(const std::filesystem::path& path);

/// cmap0 entry; index 0 is the background.
struct PlotColour {
  int r, g, b;
};

/// One figure. The constructor loads PLplot (dlopen, once per process), takes the lock and
/// starts the page (after plinit and pladv(0) the caller draws through pl(), the PLplot
/// function table of src/report/plplot_api.hpp); finish() ends the stream and puts the
/// file in place. A session destroyed without finish() (an exception while drawing) ends the
/// stream and removes the temporary file, so a half-drawn figure is never left behind.
class PlotSession {
 public:
  /// Throws std::invalid_argument for an unknown extension and std::runtime_error naming
  /// the path when the folder is not writable, PLplot cannot be loaded or the cairo driver
  /// is missing.
  PlotSession(const std::filesystem::path& path, int width_px, int height_px, std::span<const PlotColour> palette);
  ~PlotSession();
  PlotSession(const PlotSession&) = delete;
  PlotSession& operator=(const PlotSession&) = delete;

  /// Ends the figure and renames it into place; throws std::runtime_error naming the path.
  void finish();

  /// The PLplot functions (loaded); valid for the whole process.
  const PlplotApi& pl() const { return *pl_; }

 private:
  void end_stream() noexcept;

  const PlplotApi* pl_ = nullptr;
  std::unique_lock<std::mutex> lock_;
  std::filesystem::path path_, tmp_;
  int previous_stream_ = 0;
  int stream_ = 0;
  bool open_ = false;
};

}  // namespace lever
