// Arrays in: record_from_arrays.hpp.
#include "record_from_arrays.hpp"

#include <cmath>
#include <limits>
#include <optional>

#include <fmt/format.h>

#include "lever/errors.hpp"

namespace leverfit {
namespace {

constexpr const char* kExpected = "time_s|time_ms, pitch_mrad and/or yaw_mrad";

/// A number as the loader prints it (lever_csv.cpp's exact()): shortest round trip, "5.0" not "5".
std::string exact(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEni") == std::string::npos) s += ".0";
  return s;
}

[[noreturn]] void fail(int row, int column, const std::string& problem) {
  throw lever::InputError(kArraysSource, row, column, problem);
}

}  // namespace

namespace {

// The arrays' "header": which column is which (column numbers are 1-based positions).
struct ColumnRoles {
  const std::vector<double>* time = nullptr;
  const std::vector<double>* pitch = nullptr;
  const std::vector<double>* yaw = nullptr;
  double time_factor = 1.0;
  int time_col = 0, pitch_col = 0, yaw_col = 0;
  std::string time_name;
};

ColumnRoles column_roles(const ArrayColumns& in) {
  ColumnRoles k;
  for (std::size_t c = 0; c < in.columns.size(); ++c) {
    const auto& [name, values] = in.columns[c];
    const int col = static_cast<int>(c) + 1;
    if (name == "time_ms" || name == "time_s") {
      if (k.time) fail(0, col, fmt::format("two time columns ('{}' and '{}')", k.time_name, name));
      k.time = &values;
      k.time_name = name;
      k.time_factor = name == "time_s" ? 1000.0 : 1.0;
      k.time_col = col;
    } else if (name == "pitch_mrad") {
      k.pitch = &values;
      k.pitch_col = col;
    } else if (name == "yaw_mrad") {
      k.yaw = &values;
      k.yaw_col = col;
    } else {
      fail(0, col, fmt::format("unknown column '{}' (expected {})", name, kExpected));
    }
  }
  if (!k.time) fail(0, 0, "no time column (expected time_s or time_ms)");
  if (!k.pitch && !k.yaw) fail(0, 0, "no angle column (expected pitch_mrad and/or yaw_mrad)");
  for (const auto& [name, values] : in.columns) {
    if (values.size() != k.time->size()) {
      fail(0, 0, fmt::format("column {} has {} values, {} has {} (the columns must have equal lengths)", name,
                             values.size(), k.time_name, k.time->size()));
    }
  }
  if (k.time->empty()) fail(0, 0, "no data rows");
  return k;
}

// Row i's time in ms, checked as the CSV reader checks a time cell.
double row_time_ms(const ColumnRoles& k, std::size_t i) {
  const int row = static_cast<int>(i) + 1;
  const double raw_t = (*k.time)[i];
  if (std::isnan(raw_t)) fail(row, k.time_col, "a row with no time (the time cell is empty)");
  if (!std::isfinite(raw_t)) fail(row, k.time_col, fmt::format("NaN/inf not allowed (got '{}' in column {})", raw_t, k.time_name));
  const double t_ms = raw_t * k.time_factor;
  if (!std::isfinite(t_ms)) fail(row, k.time_col, fmt::format("value '{}' in column {} is out of range after unit conversion", raw_t, k.time_name));
  // Repeated and reversed tags are kept, as the front ends' CSV reading keeps them: the
  // data-quality checks (io/quality.hpp) report and handle them before any fit.
  return t_ms;
}

}  // namespace

lever::LeverRecord record_from_arrays(const ArrayColumns& in, bool drop_before_eog) {
  lever::LeverRecord r;
  r.source = kArraysSource;
  r.flight = in.flight;
  r.rocket_ref = in.rocket_ref;
  if (!std::isfinite(in.t_eog_ms)) fail(0, 0, fmt::format("t_eog_ms must be finite (got '{}'): NaN/inf not allowed", in.t_eog_ms));
  r.t_eog_ms = in.t_eog_ms;
  if (!r.flight.empty()) r.metadata.emplace_back("flight", r.flight);
  if (!r.rocket_ref.empty()) r.metadata.emplace_back("rocket", r.rocket_ref);

  const ColumnRoles k = column_roles(in);
  for (std::size_t i = 0; i < k.time->size(); ++i) {
    const int row = static_cast<int>(i) + 1;
    const double t_ms = row_time_ms(k, i);
    std::optional<double> p, y;
    for (const auto& [values, col, name, slot] :
         {std::tuple{k.pitch, k.pitch_col, "pitch_mrad", &p}, std::tuple{k.yaw, k.yaw_col, "yaw_mrad", &y}}) {
      if (!values || std::isnan((*values)[i])) continue;  // an empty cell
      if (!std::isfinite((*values)[i])) fail(row, col, fmt::format("NaN/inf not allowed (got '{}' in column {})", (*values)[i], name));
      *slot = (*values)[i];
    }
    const int samples = (p ? 1 : 0) + (y ? 1 : 0);
    if (samples == 0) continue;  // allowed: a row may carry no sample
    if (t_ms < r.t_eog_ms) {
      if (drop_before_eog) {
        r.dropped_before_eog += samples;
        continue;
      }
      fail(row, k.time_col, fmt::format("sample at {} ms is before t_eog {} ms (not free flight; such samples must be dropped)",
                                        exact(t_ms), exact(r.t_eog_ms)));
    }
    for (const auto& [v, ch] : {std::pair{p, &r.pitch}, std::pair{y, &r.yaw}}) {
      if (!v) continue;
      ch->time_ms.push_back(t_ms);
      ch->value_mrad.push_back(*v);
      ch->line.push_back(row);
    }
  }
  if (r.pitch.time_ms.empty() && r.yaw.time_ms.empty()) {
    fail(0, 0, r.dropped_before_eog > 0 ? "no samples at or after t_eog (all were dropped)" : "no samples (every angle cell is empty)");
  }
  return r;
}

ArrayColumns arrays_from_record(const lever::LeverRecord& r) {
  ArrayColumns out;
  out.t_eog_ms = r.t_eog_ms;
  out.flight = r.flight;
  out.rocket_ref = r.rocket_ref;
  std::vector<double> t, p, y;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::size_t i = 0, k = 0;
  const auto& P = r.pitch;
  const auto& Y = r.yaw;
  while (i < P.time_ms.size() || k < Y.time_ms.size()) {
    const double tp = i < P.time_ms.size() ? P.time_ms[i] : std::numeric_limits<double>::infinity();
    const double ty = k < Y.time_ms.size() ? Y.time_ms[k] : std::numeric_limits<double>::infinity();
    const double tn = std::min(tp, ty);
    t.push_back(tn);
    p.push_back(tp == tn ? P.value_mrad[i++] : nan);
    y.push_back(ty == tn ? Y.value_mrad[k++] : nan);
  }
  out.columns = {{"time_ms", t}, {"pitch_mrad", p}, {"yaw_mrad", y}};
  return out;
}

}  // namespace leverfit
