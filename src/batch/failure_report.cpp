// The printed report of a batch run's failed flights (failure_report.hpp).
#include "lever/batch/failure_report.hpp"

#include <algorithm>
#include <map>

#include <fmt/format.h>

namespace lever {

std::string failure_reason(const FlightFailure& failure) {
  const std::string& m = failure.message;
  if (!failure.path.empty() && m.size() > failure.path.size() && m.compare(0, failure.path.size(), failure.path) == 0 &&
      m[failure.path.size()] == ':') {
    return m.substr(failure.path.size());
  }
  return ": " + m;  // names another file (a rocket TOML): kept whole, after the flight's path
}

std::vector<std::string> failure_report_lines(std::vector<FlightFailure> failures, std::size_t max_lines,
                                              const std::string& summary_path) {
  std::sort(failures.begin(), failures.end(),
            [](const FlightFailure& a, const FlightFailure& b) { return a.index < b.index; });
  struct Group {
    const FlightFailure* first = nullptr;
    std::size_t count = 0;
  };
  std::vector<Group> groups;
  std::map<std::string, std::size_t> group_of;  // reason -> index in groups
  for (const FlightFailure& f : failures) {
    const auto [it, fresh] = group_of.try_emplace(failure_reason(f), groups.size());
    if (fresh) groups.push_back(Group{&f, 0});
    ++groups[it->second].count;
  }
  std::vector<std::string> lines;
  for (const Group& g : groups) {
    if (lines.size() == max_lines) {
      lines.push_back(fmt::format("{} more kinds of failure; every flight's error is in {}", groups.size() - max_lines,
                                  summary_path));
      break;
    }
    const std::string error = g.first->path + failure_reason(*g.first);
    lines.push_back(g.count == 1 ? error : fmt::format("{} flights failed the same way, e.g. {}", g.count, error));
  }
  return lines;
}

}  // namespace lever
