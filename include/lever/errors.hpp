#pragma once
// Error types shared by every module. Each carries where the problem is (file, line,
// column) so that the tools can print the brief's one-line message and pick an exit code.

#include <stdexcept>
#include <string>

namespace lever {

/// The base of the library's own refusals (InputError, FitError, ModelError): what a caller
/// that tries something and falls back catches, so that a bug (any other exception) is never
/// taken for a refusal.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A problem with an input file (CSV, rocket TOML): tools exit with status 3.
class InputError : public Error {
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
class FitError : public Error {
 public:
  using Error::Error;
};

/// A request that makes no sense for the model (e.g. a rocket that does not spin
/// for the closed form): tools exit with status 2 when it comes from flags.
class ModelError : public Error {
 public:
  using Error::Error;
};

/// Exit statuses shared by every tool.
enum ExitCode : int {
  kExitOk = 0,
  kExitUsage = 2,
  kExitInput = 3,
  kExitFit = 4,
};

}  // namespace lever
