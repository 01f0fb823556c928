#pragma once
// Error types shared by every module. Each carries where the problem is (file, line,
// column) so that the tools can print the brief's one-line message and pick an exit code.

#include <stdexcept>
#include <string>
#include <string_view>

namespace lever {

/// A problem with an input file (CSV, rocket TOML): tools exit with status 3.
class InputError : public std::runtime_error {
 public:
  /// line and column are 1-based; 0 means "not applicable".
  InputError(std::string file, int line, int column, const std::string& problem);
  const std::string& file() const noexcept { return file_; }
  int line() const noexcept { return line_; }
  int column() const noexcept { return column_; }
  const std::string& problem() const noexcept { return problem_; }

 private:
  std::string file_;
  int line_;
  int column_;
  std::string problem_;
};

/// A fit that failed or whose parameters are not identifiable: tools exit with status 4.
class FitError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A request that makes no sense for the model (e.g. a rocket that does not spin
/// for the closed form): tools exit with status 2 when it comes from flags.
class ModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Exit statuses shared by every tool (issue 3, item 5).
enum ExitCode : int {
  kExitOk = 0,
  kExitUsage = 2,
  kExitInput = 3,
  kExitFit = 4,
};

// --- The one map from errors to exit statuses (used at the app edge, app/exit_status.hpp,
// and by batch for each flight's error) --------------------------------------------------------

/// A bad invocation. The message names the flag (the library's errors never do).
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// An unexpected exception: a bug, not bad input.
inline constexpr int kExitInternal = 1;

struct ErrorExit {
  int status;
  std::string message;  ///< without the "lever-fit: " prefix
};

/// The status and message of the exception being handled; call only inside a catch block.
/// `context` (e.g. a subcommand's name) prefixes the message of an unexpected exception.
ErrorExit classify_current_exception(std::string_view context = {});

}  // namespace lever
