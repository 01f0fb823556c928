// Errors to exit statuses (exit_status.hpp).
#include "lever/app/exit_status.hpp"

#include <exception>
#include <ostream>

#include <fmt/format.h>

#include "lever/app/cli_fit.hpp"

namespace lever {

ErrorExit classify_current_exception(std::string_view context) {
  try {
    throw;
  } catch (const UsageError& e) {
    return {kExitUsage, e.what()};
  } catch (const ModelError& e) {
    return {kExitUsage, e.what()};
  } catch (const InputError& e) {
    return {kExitInput, e.what()};
  } catch (const FitError& e) {
    return {kExitFit, e.what()};
  } catch (const std::exception& e) {
    return {kExitInternal, context.empty() ? fmt::format("internal error: {}", e.what())
                                           : fmt::format("{}: internal error: {}", context, e.what())};
  } catch (...) {
    return {kExitInternal, context.empty() ? std::string("internal error: unknown exception")
                                           : fmt::format("{}: internal error: unknown exception", context)};
  }
}

int report_current_exception(std::ostream& err, std::string_view context) {
  const ErrorExit e = classify_current_exception(context);
  print_error(err, e.message);
  return e.status;
}

}  // namespace lever
