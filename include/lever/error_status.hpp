#pragma once
// The one map from errors to exit statuses (docs/architecture.md), in the common layer so
// that batch (per flight) and the application edge (app/exit_status.hpp) share it:
//
//   UsageError (a bad flag or argument)      -> 2 kExitUsage
//   ModelError (a request the model rejects) -> 2 kExitUsage
//   InputError (a bad input file)            -> 3 kExitInput
//   FitError   (failed / not identifiable)   -> 4 kExitFit
//   anything else (a bug)                    -> 1 kExitInternal, "CONTEXT: internal error: ..."
// (batch's 5, some flights failed, is a result, not an exception: batch.hpp.)

#include <stdexcept>
#include <string>
#include <string_view>

#include "lever/errors.hpp"

namespace lever {

/// A bad invocation (a flag or argument of a tool): status 2. Thrown by front ends only; the
/// message names the flag (the library's own errors never do).
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// An exception of none of the library's types: a bug, not bad input.
inline constexpr int kExitInternal = 1;

struct ErrorExit {
  int status;
  std::string message;  ///< one line's text, without the program-name prefix
};

/// The status and message of the exception being handled; call only inside a catch block.
/// `context` (a file or a subcommand) prefixes the message of an unexpected exception.
ErrorExit classify_current_exception(std::string_view context = {});

}  // namespace lever
