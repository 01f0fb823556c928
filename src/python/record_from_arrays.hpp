#pragma once
// Arrays in: a lever record from columns of numbers, with the checks the
// lever-csv loader applies to a file's rows (lever_csv.cpp) and its wording, so that arrays
// and a file with the same numbers give the same record and the same refusals. Messages name
// the source "<arrays>" and, as LINE, the 1-based row index; COL is the column's position.

#include <string>
#include <utility>
#include <vector>

#include "lever/io/lever_csv.hpp"

namespace leverfit {

inline constexpr const char* kArraysSource = "<arrays>";

struct ArrayColumns {
  /// (name, values): time_ms or time_s, and pitch_mrad and/or yaw_mrad; NaN in an angle
  /// column is an empty cell (no sample).
  std::vector<std::pair<std::string, std::vector<double>>> columns;
  double t_eog_ms = 0.0;
  std::string flight;
  std::string rocket_ref;
};

/// Throws lever::InputError as the loader does for the same rows.
lever::LeverRecord record_from_arrays(const ArrayColumns& columns, bool drop_before_eog);

/// The record on the union of its instants (time_ms, pitch_mrad, yaw_mrad; NaN where a
/// channel has no sample): what record_from_arrays() reads back to the same record.
ArrayColumns arrays_from_record(const lever::LeverRecord& record);

}  // namespace leverfit
