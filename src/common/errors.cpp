#include "lever/errors.hpp"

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
    : Error(compose(file, line, column, problem)),
      file_(std::move(file)),
      line_(line),
      column_(column),
      problem_(problem) {}

}  // namespace lever
