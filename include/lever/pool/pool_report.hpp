#pragma once
// The views of a PoolResult (docs/pool.md): pool.json (schema "lever-fit-pool/1"), the
// per-flight CSV, the text summary and the figure. They print the result only.

#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "lever/pool/pool.hpp"

namespace lever {

/// The pool.json object (Python's leverfit.pool returns it).
nlohmann::ordered_json pool_json(const PoolResult& result);

/// flights.csv: one row per pooled flight, then one per failed flight (error column set).
std::string pool_csv(const PoolResult& result);

/// The text summary `lever-fit pool` prints.
std::string format_pool(const PoolResult& result);

/// `--plot FILE.png|FILE.svg`: each flight's own estimate of each shared factor (flights.csv's
/// `F_own` +- `F_own_sigma`) against its index, the pooled value with its band, the named
/// flights in another colour (report/plot_factors.hpp). Throws std::invalid_argument
/// (format) or std::runtime_error (cannot write).
void write_pool_plot(const std::filesystem::path& path, const PoolResult& result);

}  // namespace lever
