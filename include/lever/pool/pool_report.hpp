#pragma once
// The views of a PoolResult (docs/pool.md): pool.json (schema "lever-fit-pool/1"), the
// per-flight CSV and the text summary. They print the result only.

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

}  // namespace lever
