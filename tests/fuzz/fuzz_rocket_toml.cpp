// libFuzzer target for the rocket v1 TOML parser (formats.md section 2). A finding is anything
// but a clean accept or an InputError: another exception, a crash, a sanitizer report, or an
// accepted rocket that validate() would refuse or that the two-body model cannot be built from
// with anything but a ModelError.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "lever/errors.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

namespace {

[[noreturn]] void finding(const char* what, const char* detail) {
  std::fprintf(stderr, "fuzz_rocket_toml: %s: %s\n", what, detail);
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  lever::Rocket rocket;
  try {
    rocket = lever::parse_rocket_toml(text, "fuzz.toml");
  } catch (const lever::InputError&) {
    return 0;  // a rejection is the expected outcome for most inputs
  }
  // The parser promises a validated rocket: validating again must not throw.
  try {
    lever::validate(rocket, "fuzz.toml");
  } catch (const lever::InputError& e) {
    finding("an accepted rocket fails validate()", e.what());
  }
  // A valid rocket either builds a model or is refused with a ModelError (e.g. a spin rate
  // at a resonance); nothing else may come out.
  try {
    const lever::TwoBodyModel model(rocket);
    (void)model.precession_share();
  } catch (const lever::ModelError&) {
  }
  return 0;
}
