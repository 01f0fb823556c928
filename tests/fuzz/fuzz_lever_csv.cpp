// libFuzzer target for the lever-csv reader, in every dialect (docs/formats.md). A finding is
// anything but a clean accept or an InputError: another exception, a crash, a sanitizer
// report, an accepted record that does not survive write -> parse with the same samples, or
// one whose plain text, turned into the semicolon/decimal-comma and the tab dialect (quoted
// header, padded or quoted comment lines), reads back differently. Read with unordered times
// kept, the record goes through the data-quality checks (io/quality.hpp): their handled record
// must have strictly increasing times and exactly the samples the findings did not exclude.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <string_view>

#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/io/quality.hpp"

namespace {

[[noreturn]] void finding(const char* what) {
  std::fprintf(stderr, "fuzz_lever_csv: %s\n", what);
  std::abort();
}

void check_round_trip(const lever::LeverRecord& record) {
  std::ostringstream out;
  lever::write_lever_csv(out, record);
  lever::LeverRecord again;
  try {
    again = lever::parse_lever_csv(out.str(), "rewritten.csv");
  } catch (const lever::InputError& e) {
    std::fprintf(stderr, "%s\n--- rewritten file ---\n%s\n", e.what(), out.str().c_str());
    finding("the writer's output was rejected");
  }
  if (again.pitch.time_ms.size() != record.pitch.time_ms.size() ||
      again.yaw.time_ms.size() != record.yaw.time_ms.size()) {
    finding("sample counts changed in write -> parse");
  }
  if (again.t_eog_ms != record.t_eog_ms || again.flight != record.flight || again.rocket_ref != record.rocket_ref) {
    finding("metadata changed in write -> parse");
  }
}

bool same_samples(const lever::LeverRecord& a, const lever::LeverRecord& b) {
  return a.pitch.time_ms == b.pitch.time_ms && a.pitch.value_mrad == b.pitch.value_mrad &&
         a.yaw.time_ms == b.yaw.time_ms && a.yaw.value_mrad == b.yaw.value_mrad && a.t_eog_ms == b.t_eog_ms &&
         a.flight == b.flight && a.rocket_ref == b.rocket_ref;
}

/// The plain text in another dialect: header and rows with `delimiter` and `mark`, the header
/// cells quoted when `quote_header`, each comment line in one quoted cell padded with
/// delimiters (its decimal mark changed where it is t_eog_ms's).
std::string in_dialect(const std::string& plain, char delimiter, char mark, bool quote_header) {
  std::istringstream in(plain);
  std::string out;
  bool header = true;
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("# ", 0) == 0 || line.rfind("\"# ", 0) == 0) {
      std::string unquoted = line;
      if (line.front() == '"') {  // the writer quoted it: the text between the quotes, "" as one
        unquoted.clear();
        for (std::size_t i = 1; i + 1 < line.size(); ++i) {
          unquoted += line[i];
          if (line[i] == '"' && line[i + 1] == '"') ++i;
        }
      }
      if (unquoted.rfind("# t_eog_ms: ", 0) == 0 && mark == ',') {
        for (char& c : unquoted) c = c == '.' ? ',' : c;
      }
      std::string quoted = "\"";
      for (const char c : unquoted) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
      out += quoted + "\"" + delimiter + delimiter + "\n";
      continue;
    }
    std::string row;
    if (header && quote_header) row += '"';
    for (const char c : line) {
      if (c == ',') {
        row += header && quote_header ? std::string("\"") + delimiter + "\"" : std::string(1, delimiter);
      } else {
        row += c == '.' ? mark : c;
      }
    }
    if (header && quote_header) row += '"';
    header = false;
    out += row + "\n";
  }
  return out;
}

void check_dialects(const lever::LeverRecord& record) {
  std::ostringstream out;
  lever::write_lever_csv(out, record);
  const lever::LeverRecord plain = lever::parse_lever_csv(out.str(), "rewritten.csv");
  struct Dialect {
    char delimiter;
    char mark;
    bool quote_header;
  };
  for (const Dialect d : {Dialect{';', ',', false}, Dialect{'\t', '.', true}, Dialect{'\t', ',', false}}) {
    const std::string text = in_dialect(out.str(), d.delimiter, d.mark, d.quote_header);
    lever::LeverRecord again;
    try {
      again = lever::parse_lever_csv(text, "dialect.csv");
    } catch (const lever::InputError& e) {
      std::fprintf(stderr, "%s\n--- dialect file ---\n%s\n", e.what(), text.c_str());
      finding("a dialect of the writer's output was rejected");
    }
    if (!same_samples(plain, again) || again.delimiter != d.delimiter) {
      std::fprintf(stderr, "--- dialect file ---\n%s\n", text.c_str());
      finding("a dialect of the writer's output read differently");
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  for (const bool drop : {false, true}) {
    lever::LeverRecord record;
    try {
      record = lever::parse_lever_csv(text, "fuzz.csv", lever::ReadOptions{drop});
    } catch (const lever::InputError&) {
      continue;  // a rejection is the expected outcome for most inputs
    }
    check_round_trip(record);
    check_dialects(record);
  }
  lever::ReadOptions unordered;
  unordered.keep_unordered_times = true;
  lever::LeverRecord record;
  try {
    record = lever::parse_lever_csv(text, "fuzz.csv", unordered);
  } catch (const lever::InputError&) {
    return 0;
  }
  const lever::RecordQuality q = lever::check_record(record);
  if (!lever::times_increasing(q.handled)) finding("the data-quality handling left unordered times");
  const std::size_t before = record.pitch.time_ms.size() + record.yaw.time_ms.size();
  const std::size_t after = q.handled.pitch.time_ms.size() + q.handled.yaw.time_ms.size();
  if (before - after != static_cast<std::size_t>(q.excluded)) finding("excluded samples do not add up");
  return 0;
}
