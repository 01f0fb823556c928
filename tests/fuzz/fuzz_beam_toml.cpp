// libFuzzer target for the beam v1 TOML parser (docs/modal-model.md section M7). A finding is
// anything but a clean accept or an InputError (a crash, a sanitizer report, another exception).
#include <cstdint>
#include <string_view>

#include "lever/errors.hpp"
#include "lever/io/beam_file.hpp"
#include "lever/model/modal_model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  lever::Beam beam;
  try {
    beam = lever::parse_beam_toml(text, "fuzz-beam.toml");
  } catch (const lever::InputError&) {
    return 0;
  }
  (void)lever::mass_properties(beam);
  return 0;
}
