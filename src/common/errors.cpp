#include "lever/errors.hpp"

#include <exception>

#include <fmt/format.h>

namespace lever {
namespace {
std::string compose(const std::string& file, int line, int column, const std::string& problem) {
  if (line > 0 && column > 0) return fmt::format("{}:{}:{}: {}", file, line, column, problem);
  if (line > 0) return fmt::format("{}:{}: {}", file, line, problem);
  return fmt::format("{}: {}", file, problem);
}
}  // namespace

InputError::InputError(std::string file, int line, int column, const std::string& problem)
    : std::runtime_error(compose(file, line, column, problem)),
      file_(std::move(file)),
      line_(line),
      column_(column),
      problem_(problem) {}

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

}  // namespace lever
