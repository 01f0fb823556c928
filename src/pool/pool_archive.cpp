// The archive of a pool (pool.hpp's pool_archive): walked as batch walks it (collect_flights),
// every flight read once, one rocket for all.
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "lever/batch/work_list.hpp"
#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_fingerprint.hpp"
#include "lever/pool/pool.hpp"

namespace lever {

namespace {

struct Archive {
  std::vector<PoolInput> flights;
  std::vector<std::pair<std::string, std::string>> unreadable;
  Rocket rocket;
  std::string rocket_source;
};

/// Read every flight; one rocket for all: --rocket, else the one every flight names (two
/// different rockets without --rocket are refused, naming a flight of each).
Archive read_archive(const std::vector<std::string>& inputs, const std::string& rocket_flag) {
  std::vector<BatchFlight> list;
  try {
    list = collect_flights(inputs);
  } catch (const std::invalid_argument& e) {
    throw ModelError(e.what());
  }
  Archive a;
  std::optional<std::uint64_t> fingerprint;
  std::string first_path;
  if (!rocket_flag.empty()) {
    a.rocket = resolve_rocket(rocket_flag);
    a.rocket_source = rocket_flag;
  }
  for (const BatchFlight& f : list) {
    try {
      LeverRecord record = read_lever_csv(f.path);
      if (rocket_flag.empty()) {
        std::string source;
        const Rocket r = rocket_for_record(f.rocket, record.rocket_ref, f.path, &source);
        const std::uint64_t fp = rocket_fingerprint(r);
        if (!fingerprint) {
          fingerprint = fp;
          first_path = f.path;
          a.rocket = r;
          a.rocket_source = source;
        } else if (*fingerprint != fp) {
          throw ModelError(fmt::format("the flights name two different rockets ('{}' in {}, '{}' in {}): pool one rocket "
                                       "type at a time, or give --rocket",
                                       a.rocket_source, first_path, source, f.path));
        }
      }
      if (!f.flight.empty()) record.flight = f.flight;
      a.flights.push_back({f.path, std::move(record)});
    } catch (const InputError& e) {
      a.unreadable.emplace_back(f.path, e.what());
    }
  }
  if (a.flights.empty()) {
    throw InputError(inputs.empty() ? std::string() : inputs.front(), 0, 0,
                     fmt::format("no readable flight ({} file(s) found, none readable)", list.size()));
  }
  return a;
}

}  // namespace

PoolResult pool_archive(const std::vector<std::string>& inputs, const std::string& rocket, const PoolOptions& options) {
  Archive archive = read_archive(inputs, rocket);
  PoolResult result = pool_flights(archive.flights, archive.rocket, archive.rocket_source, options);
  result.failed.insert(result.failed.begin(), archive.unreadable.begin(), archive.unreadable.end());
  return result;
}

}  // namespace lever
