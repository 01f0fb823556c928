// Rocket v1 TOML files (formats.md section 2): loading, validation and the
// `--print-rocket` table. Derived quantities and presets live in rocket.cpp.
#include "lever/io/rocket_file.hpp"

#include <algorithm>
#include <cmath>
#include <array>
#include <map>
#include <mutex>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "lever/io/detail/toml_input.hpp"
#include "lever/io/file.hpp"
#include "lever/errors.hpp"
#include "lever/recent_cache.hpp"
#include "lever/quote.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_factors.hpp"

namespace lever {
namespace {

/// A value that is not physical, with the TOML key (dotted path) to blame.
struct Problem {
  std::string key;
  std::string message;
};

/// Every numeric field with its dotted TOML key, so that checks and messages agree.
struct NumericField {
  const char* key;
  double value;
};

std::vector<NumericField> numeric_fields(const Rocket& r) {
  return {
      {"body1.mass_kg", r.body1.mass_kg},
      {"body1.axial_inertia_kg_m2", r.body1.axial_inertia_kg_m2},
      {"body1.transverse_inertia_kg_m2", r.body1.transverse_inertia_kg_m2},
      {"body1.r_m", r.body1.r_m},
      {"body1.l_m", r.body1.l_m},
      {"body1.radius_m", r.body1.radius_m},
      {"body2.mass_kg", r.body2.mass_kg},
      {"body2.axial_inertia_kg_m2", r.body2.axial_inertia_kg_m2},
      {"body2.transverse_inertia_kg_m2", r.body2.transverse_inertia_kg_m2},
      {"body2.r_m", r.body2.r_m},
      {"body2.l_m", r.body2.l_m},
      {"body2.radius_m", r.body2.radius_m},
      {"joint.stiffness_N_m_per_rad", r.stiffness_N_m_per_rad},
      {"joint.damping_N_m_s_per_rad", r.damping_N_m_s_per_rad},
      {"flight.thrust_N", r.thrust_N},
      {"flight.spin_rate_rad_s", r.spin_rate_rad_s},
  };
}

std::optional<Problem> body_problem(const RigidBody& b, const std::string& table) {
  auto positive = [&](const char* field, double v) -> std::optional<Problem> {
    if (v > 0.0) return std::nullopt;
    const std::string key = table + "." + field;
    return Problem{key, fmt::format("{} must be positive (got {})", key, v)};
  };
  if (auto p = positive("mass_kg", b.mass_kg)) return p;
  if (auto p = positive("axial_inertia_kg_m2", b.axial_inertia_kg_m2)) return p;
  if (auto p = positive("transverse_inertia_kg_m2", b.transverse_inertia_kg_m2)) return p;
  if (auto p = positive("radius_m", b.radius_m)) return p;
  // Principal inertias of a rigid body obey A <= 2 J (J = B = C for an axisymmetric body).
  if (b.transverse_inertia_kg_m2 < 0.5 * b.axial_inertia_kg_m2) {
    const std::string key = table + ".transverse_inertia_kg_m2";
    return Problem{key, fmt::format("{} must be at least half of {}.axial_inertia_kg_m2 "
                                    "(got {} < {}/2): no rigid body has such inertias",
                                    key, table, b.transverse_inertia_kg_m2, b.axial_inertia_kg_m2)};
  }
  return std::nullopt;
}

/// The first non-physical value, or nullopt. Shared by validate() (no position) and
/// parse_rocket_toml() (which adds the key's line and column).
std::optional<Problem> first_problem(const Rocket& r) {
  for (const NumericField& f : numeric_fields(r)) {
    if (!std::isfinite(f.value))
      return Problem{f.key, fmt::format("{} must be finite (got {})", f.key, f.value)};
  }
  if (auto p = body_problem(r.body1, "body1")) return p;
  if (auto p = body_problem(r.body2, "body2")) return p;
  const double d1_m = r.body1.r_m + r.body1.l_m;
  if (!(d1_m > 0.0))
    return Problem{"body1.l_m", fmt::format("body1.r_m + body1.l_m (d1, P -> R) must be positive (got {})", d1_m)};
  const double d2_m = r.body2.r_m + r.body2.l_m;
  if (!(d2_m > 0.0))
    return Problem{"body2.l_m", fmt::format("body2.r_m + body2.l_m (d2, R -> Q) must be positive (got {})", d2_m)};
  if (!(r.stiffness_N_m_per_rad > 0.0))
    return Problem{"joint.stiffness_N_m_per_rad",
                   fmt::format("joint.stiffness_N_m_per_rad must be positive (got {})", r.stiffness_N_m_per_rad)};
  if (r.damping_N_m_s_per_rad < 0.0)
    return Problem{"joint.damping_N_m_s_per_rad",
                   fmt::format("joint.damping_N_m_s_per_rad must not be negative (got {})", r.damping_N_m_s_per_rad)};
  if (r.spin_rate_rad_s == 0.0)
    return Problem{"flight.spin_rate_rad_s",
                   "flight.spin_rate_rad_s must be nonzero: the closed-form model is for spinning rockets"};
  for (std::size_t i = 0; i < r.tolerance.size(); ++i) {
    const double t = r.tolerance[i];
    if (!(std::isfinite(t) && t >= 0.0 && t < 1.0)) {
      const std::string key = "tolerance." + rocket_factor_names()[i];
      return Problem{key, fmt::format("{} must be a relative 1-sigma in [0, 1) (got {})", key, t)};
    }
  }
  return std::nullopt;
}

const char* type_name(toml::node_type t) {
  switch (t) {
    case toml::node_type::table: return "table";
    case toml::node_type::array: return "array";
    case toml::node_type::string: return "string";
    case toml::node_type::integer: return "integer";
    case toml::node_type::floating_point: return "float";
    case toml::node_type::boolean: return "boolean";
    case toml::node_type::date: return "date";
    case toml::node_type::time: return "time";
    case toml::node_type::date_time: return "date-time";
    case toml::node_type::none: break;
  }
  return "nothing";
}

/// Reads typed values out of the parsed document, remembering where each key was so that
/// a later validation problem can point at its line.
class TomlReader {
 public:
  TomlReader(const toml::table& root, std::string source) : root_(root), source_(std::move(source)) {}

  const toml::table& table(const std::string& name) {
    const toml::node* node = root_.get(name);
    if (node == nullptr) throw error(0, 0, fmt::format("missing table [{}]", name));
    const toml::table* t = node->as_table();
    if (t == nullptr) {
      throw error(position(root_, name),
                  fmt::format("{} must be a table (got {})", name, type_name(node->type())));
    }
    return *t;
  }

  double number(const toml::table& t, const std::string& table_name, const std::string& field) {
    const std::string key = table_name + "." + field;
    const toml::node& node = require(t, table_name, field, key);
    if (const auto* i = node.as_integer()) return static_cast<double>(i->get());
    if (const auto* f = node.as_floating_point()) return f->get();
    throw error(position(t, field), fmt::format("{} must be a number (got {})", key, type_name(node.type())));
  }

  std::string string(const std::string& key) {
    const toml::node& node = require(root_, "", key, key);
    if (const auto* s = node.as_string()) return s->get();
    throw error(position(root_, key), fmt::format("{} must be a string (got {})", key, type_name(node.type())));
  }

  /// Line and column of a dotted key read so far ({0, 0} when unknown).
  std::pair<int, int> where(const std::string& key) const {
    auto it = positions_.find(key);
    return it == positions_.end() ? std::pair{0, 0} : it->second;
  }

 private:
  const toml::node& require(const toml::table& t, const std::string& table_name, const std::string& field,
                            const std::string& key) {
    const toml::node* node = t.get(field);
    if (node == nullptr) {
      // Point at the table header when there is one: that is where the key belongs.
      const auto& begin = t.source().begin;
      const int line = table_name.empty() ? 0 : static_cast<int>(begin.line);
      throw error(line, 0, fmt::format("missing key {}", key));
    }
    positions_[key] = position(t, field);
    return *node;
  }

  static std::pair<int, int> position(const toml::table& t, const std::string& field) {
    auto it = t.find(field);
    if (it == t.end()) return {0, 0};
    const auto& begin = it->first.source().begin;
    return {static_cast<int>(begin.line), static_cast<int>(begin.column)};
  }

  InputError error(std::pair<int, int> line_column, const std::string& problem) const {
    return error(line_column.first, line_column.second, problem);
  }
  InputError error(int line, int column, const std::string& problem) const {
    return InputError(source_, line, column, problem);
  }

  const toml::table& root_;
  std::string source_;
  std::map<std::string, std::pair<int, int>> positions_;
};

RigidBody read_body(TomlReader& reader, const std::string& name) {
  const toml::table& t = reader.table(name);
  RigidBody b;
  b.mass_kg = reader.number(t, name, "mass_kg");
  b.axial_inertia_kg_m2 = reader.number(t, name, "axial_inertia_kg_m2");
  b.transverse_inertia_kg_m2 = reader.number(t, name, "transverse_inertia_kg_m2");
  b.r_m = reader.number(t, name, "r_m");
  b.l_m = reader.number(t, name, "l_m");
  b.radius_m = reader.number(t, name, "radius_m");
  return b;
}

std::pair<int, int> line_column(const toml::source_region& s) {
  return {static_cast<int>(s.begin.line), static_cast<int>(s.begin.column)};
}

/// The optional table [name] of the file (nullptr when absent), refused when it is no table.
const toml::table* optional_table(const toml::table& root, const char* name, const std::string& source) {
  const toml::node* node = root.get(name);
  if (node == nullptr) return nullptr;
  const toml::table* t = node->as_table();
  if (t == nullptr) {
    const auto [line, column] = line_column(node->source());
    throw InputError(source, line, column, fmt::format("{} must be a table (got {})", name, type_name(node->type())));
  }
  return t;
}

/// The number `key` of an optional table holds (an integer or a float; anything else refused).
double optional_table_number(const toml::node& value, const std::string& key, const std::string& source,
                             std::pair<int, int> at) {
  if (const auto* n = value.as_integer()) return static_cast<double>(n->get());
  if (const auto* f = value.as_floating_point()) return f->get();
  throw InputError(source, at.first, at.second, fmt::format("{} must be a number (got {})", key, type_name(value.type())));
}

/// The optional [tolerance] table: relative 1-sigma per rocket factor (rocket_factors.hpp).
/// Unlike the rest of the file, an unknown key here is refused: a misspelt tolerance that is
/// silently ignored would make the reported sigma(rocket) too small.
void read_tolerances(const toml::table& root, const std::string& source, Rocket& r) {
  const toml::table* t = optional_table(root, "tolerance", source);
  if (t == nullptr) return;
  for (const auto& [key, value] : *t) {
    const auto [line, column] = line_column(key.source());
    const int i = rocket_factor_index(key.str());
    if (i < 0) {
      throw InputError(source, line, column,
                       fmt::format("tolerance.{} is not a rocket factor (factors: {})", key.str(),
                                   fmt::join(rocket_factor_names(), ", ")));
    }
    const double v = optional_table_number(value, "tolerance." + std::string(key.str()), source, {line, column});
    // A relative 1-sigma of 100% or more leaves the property's sign undetermined: no
    // linearised propagation means anything there.
    if (!(std::isfinite(v) && v >= 0.0 && v < 1.0)) {
      throw InputError(source, line, column,
                       fmt::format("tolerance.{} must be a relative 1-sigma in [0, 1) (got {})", key.str(), v));
    }
    r.tolerance[static_cast<std::size_t>(i)] = v;
  }
}

/// The optional [goal] table: `mallaunch_rate_mrad_s`, the goal the flights' total rate is
/// decided against (docs/goal.md). An unknown key here is refused, as in [tolerance]: a
/// misspelt goal silently replaced by the default would decide against the wrong number.
void read_goal(const toml::table& root, const std::string& source, Rocket& r) {
  const toml::table* t = optional_table(root, "goal", source);
  if (t == nullptr) return;
  for (const auto& [key, value] : *t) {
    const auto [line, column] = line_column(key.source());
    if (key.str() != "mallaunch_rate_mrad_s") {
      throw InputError(source, line, column,
                       fmt::format("goal.{} is not a goal field (fields: mallaunch_rate_mrad_s)", key.str()));
    }
    const double v = optional_table_number(value, "goal.mallaunch_rate_mrad_s", source, {line, column});
    if (!(std::isfinite(v) && v > 0.0)) {
      throw InputError(source, line, column,
                       fmt::format("goal.mallaunch_rate_mrad_s must be a rate above 0 mrad/s (got {})", v));
    }
    r.goal_mrad_s = v;
  }
}

}  // namespace

namespace {

/// The last few rocket files parsed. A batch reads the same rocket file for every flight of
/// an archive, and parsing it (toml++, 60 us) cost half as much as the fit. The result is a
/// pure function of the text and the source name (which appears in messages), so an entry
/// is reused only for exactly the same bytes and name; failures are never remembered.
using ParsedRockets = RecentCache<std::pair<std::string, std::string>, Rocket, 4>;  // (source, text)

ParsedRockets& parsed_rockets() {
  static ParsedRockets cache;
  return cache;
}

Rocket parse_rocket_toml_uncached(std::string_view text, const std::string& source);

}  // namespace

Rocket parse_rocket_toml(std::string_view text, const std::string& source) {
  const auto same = [&](const std::pair<std::string, std::string>& k) { return k.first == source && k.second == text; };
  if (std::optional<Rocket> known = parsed_rockets().find_if(same)) return *known;
  Rocket r = parse_rocket_toml_uncached(text, source);
  parsed_rockets().remember({source, std::string(text)}, r);
  return r;
}

namespace {

Rocket parse_rocket_toml_uncached(std::string_view text, const std::string& source) {
  const toml::table root = detail::parse_toml(text, source);
  // Unknown keys are ignored on purpose: files may carry notes or future fields.
  TomlReader reader(root, source);
  Rocket r;
  r.name = reader.string("name");
  r.body1 = read_body(reader, "body1");
  r.body2 = read_body(reader, "body2");
  const toml::table& joint = reader.table("joint");
  r.stiffness_N_m_per_rad = reader.number(joint, "joint", "stiffness_N_m_per_rad");
  r.damping_N_m_s_per_rad = reader.number(joint, "joint", "damping_N_m_s_per_rad");
  const toml::table& flight = reader.table("flight");
  r.thrust_N = reader.number(flight, "flight", "thrust_N");
  r.spin_rate_rad_s = reader.number(flight, "flight", "spin_rate_rad_s");
  read_tolerances(root, source, r);
  read_goal(root, source, r);

  if (auto problem = first_problem(r)) {
    const auto [line, column] = reader.where(problem->key);
    throw InputError(source, line, column, problem->message);
  }
  return r;
}

}  // namespace

Rocket load_rocket_file(const std::filesystem::path& path) {
  return parse_rocket_toml(read_input_file(path, path.string()), path.string());
}

Rocket resolve_rocket(const std::string& name_or_path, const std::filesystem::path& base_dir) {
  for (const std::string& preset : preset_names()) {
    if (name_or_path == preset) return rocket_preset(preset);
  }
  std::filesystem::path path(name_or_path);
  if (path.is_relative() && !base_dir.empty()) path = base_dir / path;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw InputError(path.string(), 0, 0,
                     fmt::format("cannot read file: no such rocket file, and {} is not a preset ({})",
                                 quote_input(name_or_path), fmt::join(preset_names(), ", ")));
  }
  return load_rocket_file(path);
}

void validate(const Rocket& rocket, const std::string& source) {
  if (auto problem = first_problem(rocket)) throw InputError(source, 0, 0, problem->message);
}

std::string describe(const Rocket& r) {
  const DerivedQuantities q = derive(r);
  std::string out = fmt::format("Rocket: {}\n", r.name);
  auto body_row = [&](const char* what, const char* unit, double v1, double v2) {
    out += fmt::format("  {:<34} {:<10} {:>14.7g} {:>14.7g}\n", what, unit, v1, v2);
  };
  auto row = [&](const char* what, const char* unit, double v) {
    out += fmt::format("  {:<34} {:<10} {:>14.7g}\n", what, unit, v);
  };
  out += fmt::format("  {:<34} {:<10} {:>14} {:>14}\n", "Inputs", "unit", "body 1 (aft)", "body 2 (fwd)");
  body_row("mass m1, m2", "kg", r.body1.mass_kg, r.body2.mass_kg);
  body_row("axial inertia A1, A2", "kg m^2", r.body1.axial_inertia_kg_m2, r.body2.axial_inertia_kg_m2);
  body_row("transverse inertia J1, J2", "kg m^2", r.body1.transverse_inertia_kg_m2,
           r.body2.transverse_inertia_kg_m2);
  body_row("r1 (P->C1), r2 (R->C2)", "m", r.body1.r_m, r.body2.r_m);
  body_row("l1 (C1->R), l2 (C2->Q)", "m", r.body1.l_m, r.body2.l_m);
  body_row("radius", "m", r.body1.radius_m, r.body2.radius_m);
  row("joint stiffness k", "N m/rad", r.stiffness_N_m_per_rad);
  row("joint damping c", "N m s/rad", r.damping_N_m_s_per_rad);
  row("thrust F_T", "N", r.thrust_N);
  row("spin rate Omega1", "rad/s", r.spin_rate_rad_s);
  row("spin rate Omega1 / (2 pi)", "Hz", r.spin_rate_rad_s / (2.0 * std::numbers::pi));
  out += fmt::format("  {:<34} {:<10} {:>14}\n", "Derived", "unit", "value");
  row("m = m1 + m2", "kg", q.m_kg);
  row("sigma = m1 m2 / m", "kg", q.sigma_kg);
  row("I_A = A1 + A2", "kg m^2", q.I_A_kg_m2);
  row("I_T = J1 + J2 + sigma (l1+r2)^2", "kg m^2", q.I_T_kg_m2);
  row("l_C (P->C)", "m", q.l_C_m);
  row("d1 = l1 + r1 (P->R)", "m", q.d1_m);
  row("d2 = l2 + r2 (R->Q)", "m", q.d2_m);
  row("d = d1 + d2 (P->Q)", "m", q.d_m);
  row("k1 = d / d1", "-", q.k1);
  row("k2 = d / d2", "-", q.k2);
  return out;
}

}  // namespace lever

namespace lever {

namespace {

/// A `# rocket:` line that names neither a preset nor a file: the CSV is the input to blame
/// (a copied record keeps the line of the folder it came from), with what was tried and the
/// flag that overrides it, naming the preset the file was probably made for.
InputError unresolved_rocket_ref(const std::string& rocket_ref, const std::filesystem::path& csv_path,
                                 const std::filesystem::path& tried) {
  const std::filesystem::path folder = csv_path.parent_path();
  const std::string stem = std::filesystem::path(rocket_ref).stem().string();
  const std::vector<std::string> presets = preset_names();
  std::string example;
  if (std::find(presets.begin(), presets.end(), stem) != presets.end()) {
    example = fmt::format(" (e.g. --rocket {})", stem);
  }
  return InputError(
      csv_path.string(), 0, 0,
      fmt::format("its '# rocket: {}' is no rocket file and no preset ({}): tried {}, relative to the CSV's folder "
                  "{}; give the rocket with --rocket NAME|FILE{}, or correct the '# rocket:' line",
                  printable(rocket_ref), fmt::join(presets, ", "), printable(tried.string()),
                  printable(folder.empty() ? std::string(".") : folder.string()), example));
}

}  // namespace

Rocket rocket_for_record(const std::string& rocket_flag, const std::string& rocket_ref,
                         const std::filesystem::path& csv_path, std::string* source) {
  if (!rocket_flag.empty()) {
    if (source) *source = rocket_flag;
    return resolve_rocket(rocket_flag);
  }
  if (!rocket_ref.empty()) {
    if (source) *source = rocket_ref;
    for (const std::string& preset : preset_names()) {
      if (rocket_ref == preset) return rocket_preset(preset);
    }
    const std::filesystem::path folder = csv_path.parent_path();
    const std::filesystem::path tried = std::filesystem::path(rocket_ref).is_relative() ? folder / rocket_ref
                                                                                          : std::filesystem::path(rocket_ref);
    std::error_code ec;
    if (!std::filesystem::exists(tried, ec)) throw unresolved_rocket_ref(rocket_ref, csv_path, tried);
    return load_rocket_file(tried);
  }
  throw InputError(csv_path.string(), 0, 0,
                   fmt::format("no rocket: the file has no '# rocket:' line and no rocket was given "
                               "(presets: {}; or a rocket TOML file)",
                               fmt::join(preset_names(), ", ")));
}

}  // namespace lever
