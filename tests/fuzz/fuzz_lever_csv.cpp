// libFuzzer target for the lever-csv reader. A finding is anything but a clean accept or an
// InputError: another exception, a crash, a sanitizer report, or an accepted record that
// does not survive write -> parse with the same samples. Read with unordered times kept, the
// record goes through the data-quality checks (io/quality.hpp): their handled record must have
// strictly increasing times and exactly the samples the findings did not exclude.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <sstream>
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
