#pragma once
// Internal to the batch layer: one flight, from its bytes to its results.jsonl line and
// summary.csv row (docs/batch.md, "What is computed"). The file is read once: the bytes
// that are hashed are the bytes that are parsed.

#include <cstdint>
#include <exception>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>

#include "lever/batch/work_list.hpp"
#include "lever/estimation/goal.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

namespace lever::detail {

/// A flight's file as read: its bytes (nullopt: unreadable), the record parsed from them or
/// why not, and the rocket reference that decides its settings.
struct LoadedFlight {
  std::optional<std::string> bytes;
  std::optional<LeverRecord> record;
  std::exception_ptr error;  ///< InputError when the file could not be read or parsed
  std::string rocket_ref;    ///< --rocket, manifest rocket, else the CSV's `# rocket:`
  std::filesystem::path base;  ///< folder a relative `# rocket:` is resolved against
};

LoadedFlight load_flight(const BatchFlight& flight, const std::string& rocket_arg);

/// A rocket resolved once per (argument, `# rocket:` reference, CSV folder), shared by every
/// flight that names it: a 10,000-flight archive of one rocket file parses it once.
class RocketCache {
 public:
  struct Entry {
    Rocket rocket;
    std::string source;           ///< as rocket_for_record names it
    std::exception_ptr error;     ///< InputError when it cannot be resolved
    /// When the error is the CSV's (its `# rocket:` names nothing, or it has none): the
    /// problem, which each flight of the folder reports under its own path.
    std::string csv_problem;
    std::uint64_t fingerprint = 0;  ///< rocket_fingerprint, or a fixed value for "no rocket"
    /// Its two-body model, built once (flight_model), or why not (InputError naming `source`).
    std::shared_ptr<const TwoBodyModel> model;
    std::exception_ptr model_error;
  };
  /// Thread-safe; the entry lives as long as the cache.
  const Entry& get(const std::string& rocket_arg, const std::string& record_ref, const std::string& csv_path);

 private:
  std::mutex mutex_;
  std::unordered_map<std::string, std::unique_ptr<Entry>> entries_;
};

/// What decides a flight's result besides its bytes: the schema, --diagnose, the goal request
/// (--goal-mrad-s, --confidence), the rocket argument and the rocket itself (its fingerprint,
/// which holds the rocket file's goal). --resume reuses a result only when its stored settings
/// equal this.
std::uint64_t settings_hash(bool diagnose, const GoalRequest& goal, const std::string& rocket_arg,
                            const RocketCache::Entry& rocket);

struct FlightOutcome {
  std::string line;   ///< the results.jsonl line, no newline
  std::string row;    ///< its summary.csv row, no newline
  bool ok = false;
  std::string error;  ///< one line, for standard error
};

/// Fit (and with `diagnose`, diagnose) one loaded flight. Never throws for the flight's own
/// faults: they become its error line, with the status `lever-fit FILE` would exit with.
FlightOutcome process_flight(const BatchFlight& flight, const LoadedFlight& loaded, const RocketCache::Entry& rocket,
                             std::uint64_t settings, bool diagnose, const GoalRequest& goal);

/// The outcome of a flight whose processing failed unexpectedly (a bug, not its data).
FlightOutcome internal_error_outcome(const BatchFlight& flight, const LoadedFlight& loaded, std::uint64_t settings,
                                     const std::string& what);

}  // namespace lever::detail
