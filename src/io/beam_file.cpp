// Beam v1 TOML files (docs/modal-model.md section M7): parsing with the line of each bad value,
// loading, and the writer whose text the parser reads back. The physical checks are the
// model's (first_beam_problem).
#include "lever/io/beam_file.hpp"

#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <toml++/toml.h>

#include "lever/errors.hpp"
#include "lever/io/detail/toml_input.hpp"
#include "lever/io/file.hpp"

namespace lever {
namespace {

double toml_number(const toml::table& t, const std::string& key, const std::string& where, const std::string& source) {
  const toml::node* node = t.get(key);
  if (node == nullptr) {
    throw InputError(source, static_cast<int>(t.source().begin.line), 0, fmt::format("missing key {}{}", where, key));
  }
  if (const auto* i = node->as_integer()) return static_cast<double>(i->get());
  if (const auto* f = node->as_floating_point()) return f->get();
  throw InputError(source, static_cast<int>(node->source().begin.line), static_cast<int>(node->source().begin.column),
                   fmt::format("{}{} must be a number", where, key));
}

}  // namespace

Beam parse_beam_toml(std::string_view text, const std::string& source) {
  const toml::table root = detail::parse_toml(text, source);
  Beam b;
  const toml::node* name = root.get("name");
  if (name == nullptr || !name->is_string()) throw InputError(source, 0, 0, "missing string key name");
  b.name = name->as_string()->get();
  b.x_aft_m = toml_number(root, "x_aft_m", "", source);
  b.x_Q_m = toml_number(root, "x_Q_m", "", source);
  b.axial_inertia_kg_m2 = toml_number(root, "axial_inertia_kg_m2", "", source);
  b.damping_s = toml_number(root, "damping_s", "", source);
  const toml::node* segs = root.get("segment");
  if (segs == nullptr || !segs->is_array_of_tables())
    throw InputError(source, 0, 0, "missing [[segment]] tables (the beam's uniform pieces)");
  std::vector<int> lines;
  int i = 0;
  for (const toml::node& node : *segs->as_array()) {
    const toml::table& t = *node.as_table();
    const std::string where = fmt::format("segment[{}].", i++);
    BeamSegment s;
    s.x_end_m = toml_number(t, "x_end_m", where, source);
    s.mass_per_length_kg_m = toml_number(t, "mass_per_length_kg_m", where, source);
    s.EI_N_m2 = toml_number(t, "EI_N_m2", where, source);
    b.segments.push_back(s);
    lines.push_back(static_cast<int>(t.source().begin.line));
  }
  if (auto p = first_beam_problem(b)) {
    int line = 0;
    if (p->key.rfind("segment[", 0) == 0) {
      const std::size_t idx = std::stoul(p->key.substr(8));
      if (idx < lines.size()) line = lines[idx];
    } else if (const toml::node* n = root.get(p->key)) {
      line = static_cast<int>(n->source().begin.line);
    }
    throw InputError(source, line, 0, p->message);
  }
  return b;
}

Beam load_beam_file(const std::filesystem::path& path) {
  return parse_beam_toml(read_input_file(path, path.string()), path.string());
}

std::string format_beam_toml(const Beam& b, std::string_view comment) {
  std::string out;
  std::istringstream lines{std::string(comment)};
  for (std::string line; std::getline(lines, line);) out += line.empty() ? "#\n" : "# " + line + "\n";
  auto keyed = [&](const std::string& assignment, const char* note) { out += fmt::format("{:<36}# {}\n", assignment, note); };
  out += fmt::format("name = \"{}\"\n", b.name);
  keyed(fmt::format("x_aft_m = {:.10g}", b.x_aft_m), "aft end of the beam (x from P, forward)");
  keyed(fmt::format("x_Q_m = {:.10g}", b.x_Q_m), "forward launcher support Q");
  keyed(fmt::format("axial_inertia_kg_m2 = {:.10g}", b.axial_inertia_kg_m2), "I_A, carried by the reference frame");
  keyed(fmt::format("damping_s = {:.10g}", b.damping_s), "Kelvin-Voigt: damping moment = damping_s EI dk/dt");
  for (const BeamSegment& s : b.segments) {
    out += fmt::format("\n[[segment]]\nx_end_m = {:.10g}\nmass_per_length_kg_m = {:.10g}\nEI_N_m2 = {:.10g}\n", s.x_end_m,
                       s.mass_per_length_kg_m, s.EI_N_m2);
  }
  return out;
}

}  // namespace lever
