// Errors to exit statuses (exit_status.hpp).
#include "lever/app/exit_status.hpp"

#include <exception>
#include <ostream>

#include <fmt/format.h>

#include "lever/app/cli_fit.hpp"

namespace lever {

int report_current_exception(std::ostream& err, std::string_view context) {
  const ErrorExit e = classify_current_exception(context);
  print_error(err, e.message);
  return e.status;
}

}  // namespace lever
