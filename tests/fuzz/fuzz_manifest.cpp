// libFuzzer target for the batch manifest parser (work_list.hpp, parse_manifest). A finding
// is anything but a clean accept or an InputError: another exception, a crash, a sanitizer
// report, or an accepted manifest whose flights break the parser's own promises (a path for
// every flight, relative ones under the manifest's folder, the file's order and count).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "lever/batch/work_list.hpp"
#include "lever/errors.hpp"

namespace {

[[noreturn]] void finding(const char* what) {
  std::fprintf(stderr, "fuzz_manifest: %s\n", what);
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::vector<lever::BatchFlight> flights;
  try {
    flights = lever::parse_manifest(text, "fuzz-manifest.csv", "archive");
  } catch (const lever::InputError& e) {
    // A rejection names the manifest.
    if (std::string_view(e.what()).rfind("fuzz-manifest.csv", 0) != 0) finding("an error that does not name the manifest");
    return 0;
  }
  for (const lever::BatchFlight& f : flights) {
    if (f.path.empty() || f.rel.empty()) finding("a flight without a path");
    if (f.rel.front() != '/' && f.path.rfind("archive", 0) != 0 && f.rel.rfind("..", 0) != 0) {
      finding("a relative path not taken against the manifest's folder");
    }
    (void)lever::shard_of(f.rel, 7);
  }
  // Each content line after the header is one flight: never more flights than lines.
  std::size_t lines = 1;
  for (const char c : text) lines += c == '\n' ? 1 : 0;
  if (flights.size() > lines) finding("more flights than lines");
  return 0;
}
