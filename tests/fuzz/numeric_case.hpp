#pragma once
// Shared by the numeric fuzzers (fuzz_fit_numbers, fuzz_diagnose_numbers; issue 14 item 4):
// turns any byte string into a VALID lever-csv record plus fit options, so that libFuzzer
// explores the numerical path (fit, covariance, report, diagnose) rather than the parser.
//
// Byte layout, read from the front; a missing byte reads as 0, so every input is a case
// (tests/fuzz/make_numeric_corpus.py writes the degenerate seeds with this layout):
//   0      flags: bit0 rocket gem8 (else gem7); bit1 --method both; bit2 noise given;
//          bit3 t_max set; bits4-5 loss (1 huber, 2 cauchy, else none)
//   1      fixed parameters: bits 0-5 when bits 6 and 7 are both set, else none
//   2      number of instants (capped by the target)
//   3      time mode: 0 uniform spacing, 1 per-step spacing (u32 per step), 2 1 ns spacing
//   4-7    u32 spacing in ns (mode 0): 1 + value % 20e6 (1 ns .. 20 ms)
//   8-11   u32 first instant after EOG in ns: value % 300e6
//   12-15  i32 t_eog on the file's clock in us (a constant clock offset, +-2147 s)
//   16     channels: 0 both, 1 pitch only, 2 yaw only, 3 one byte per instant (bit0 pitch,
//          bit1 yaw), 4 alternating, 5 one sample per channel
//   17     values: 0 model + noise, 1 all equal, 2 raw (i32 per sample, x 1e-3 mrad..),
//          3 model x 1e6 + noise (angles of order 1e6 rad)
//   18-29  6 x i16 parameters: angles x 10 mrad, rates x 500 mrad/s, misalignment x 5 mrad
//   30-31  u16 noise: 10^(-6 + 7 u / 65535) mrad (1e-6 .. 10 mrad)
//   32-39  u64 seed of the noise generator
//   40-43  i32 constant value (mode 1) in 1e-3 mrad
//   44-45  u16 given noise / loss scale / t_max factor
//   then   per-instant bytes as the modes above ask (spacings, channel bytes, raw values)

#include <cmath>
#include <cstdint>
#include <cstring>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "lever/errors.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/two_body.hpp"
#include "lever/report/report.hpp"

namespace fuzzcase {

/// Front-to-back reader; past the end every value is 0.
class Bytes {
 public:
  Bytes(const uint8_t* data, size_t size) : p_(data), n_(size) {}
  uint8_t u8() { return i_ < n_ ? p_[i_++] : (i_++, uint8_t{0}); }
  uint16_t u16() { return static_cast<uint16_t>(u8() | (u8() << 8)); }
  uint32_t u32() { return static_cast<uint32_t>(u16()) | (static_cast<uint32_t>(u16()) << 16); }
  uint64_t u64() { return static_cast<uint64_t>(u32()) | (static_cast<uint64_t>(u32()) << 32); }
  int16_t i16() { return static_cast<int16_t>(u16()); }
  int32_t i32() { return static_cast<int32_t>(u32()); }

 private:
  const uint8_t* p_;
  size_t n_;
  size_t i_ = 0;
};

/// Deterministic normal deviates (splitmix64 + Box-Muller): the noise of a case depends on
/// its bytes only.
class Noise {
 public:
  explicit Noise(uint64_t seed) : s_(seed) {}
  double normal() {
    const double u1 = (static_cast<double>(next() >> 11) + 1.0) * 0x1.0p-53;
    const double u2 = static_cast<double>(next() >> 11) * 0x1.0p-53;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * 3.141592653589793 * u2);
  }

 private:
  uint64_t next() {
    uint64_t z = (s_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  uint64_t s_;
};

struct Case {
  lever::LeverRecord record;  ///< as the CSV loader returned it
  std::string rocket;         ///< preset name
  lever::FitOptions options;
  lever::Method method = lever::Method::kLeastSquares;
  std::optional<double> t_max_ms;
  std::string csv;            ///< the record as a file: `lever-fit` reproduces a finding from it
};

/// The case of `data`, or nothing when the bytes describe no samples at all. The record goes
/// through write_lever_csv -> parse_lever_csv, so it is exactly what a user's file gives.
inline std::optional<Case> make_case(const uint8_t* data, size_t size, int max_instants) {
  Bytes in(data, size);
  Case c;
  const uint8_t flags = in.u8();
  c.rocket = (flags & 1) ? "gem8" : "gem7";
  if (flags & 2) c.method = lever::Method::kBoth;
  const uint8_t fixed = in.u8();
  const int n = std::min<int>(in.u8(), max_instants);
  const uint8_t time_mode = in.u8() % 3;
  const uint32_t dt_raw = in.u32();
  const int64_t start_ns = in.u32() % 300'000'000u;
  const double t_eog_ms = in.i32() * 1e-3;
  const uint8_t channel_mode = in.u8() % 6;
  const uint8_t value_mode = in.u8() % 4;
  const double ranges[lever::kNumParams] = {10.0, 10.0, 500.0, 500.0, 5.0, 5.0};
  lever::Params p;
  for (int j = 0; j < lever::kNumParams; ++j) p(j) = in.i16() / 32767.0 * ranges[j];
  const double noise_mrad = std::pow(10.0, -6.0 + 7.0 * in.u16() / 65535.0);
  Noise noise(in.u64());
  const double constant_mrad = in.i32() * 1e-3;
  const double factor = 0.05 + 4.0 * in.u16() / 65535.0;

  if ((fixed & 0xc0) == 0xc0) {
    for (int j = 0; j < lever::kNumParams; ++j) {
      if (fixed & (1 << j)) c.options.fixed[static_cast<size_t>(j)] = p(j);
    }
  }
  if (flags & 4) {
    c.options.pitch_noise_mrad = noise_mrad * factor;
    c.options.yaw_noise_mrad = noise_mrad * factor;
  }
  const int loss = (flags >> 4) & 3;
  if (loss == 1 || loss == 2) {
    c.options.loss.kind = loss == 1 ? lever::LossKind::kHuber : lever::LossKind::kCauchy;
    c.options.loss.scale_mrad = noise_mrad * factor;
  }

  // Instants on an integer nanosecond grid: the writer's 6 decimals of ms keep them exact.
  std::vector<int64_t> t_ns;
  int64_t t = start_ns;
  for (int i = 0; i < n; ++i) {
    t_ns.push_back(t);
    if (time_mode == 0) t += 1 + dt_raw % 20'000'000u;
    if (time_mode == 1) t += 1 + in.u32() % 20'000'000u;
    if (time_mode == 2) t += 1;
  }
  if (flags & 8) c.t_max_ms = (n > 0 ? static_cast<double>(t_ns.back()) * 1e-6 : 1.0) * factor / 4.0 + 1e-6;

  lever::TwoBodyModel model(lever::rocket_preset(c.rocket));
  lever::LeverRecord r;
  r.rocket_ref = c.rocket;
  r.flight = "fuzz";
  r.t_eog_ms = t_eog_ms;
  const double scale = value_mode == 3 ? 1e6 : 1.0;
  for (int i = 0; i < n; ++i) {
    bool pitch = true, yaw = true;
    if (channel_mode == 1) yaw = false;
    if (channel_mode == 2) pitch = false;
    if (channel_mode == 3) {
      const uint8_t b = in.u8();
      pitch = b & 1;
      yaw = b & 2;
    }
    if (channel_mode == 4) (i % 2 ? pitch : yaw) = false;
    if (channel_mode == 5) {
      pitch = i == 0;
      yaw = i == 1;
    }
    const double t_s = static_cast<double>(t_ns[static_cast<size_t>(i)]) * 1e-9;
    const lever::NoseAngles a = model.nose_angles(lever::to_si(p * scale), t_s);
    auto value = [&](double model_rad) {
      if (value_mode == 1) return constant_mrad;
      if (value_mode == 2) return in.i32() * 1e-3;
      return model_rad * 1000.0 + noise_mrad * noise.normal();
    };
    const double time_ms = t_eog_ms + static_cast<double>(t_ns[static_cast<size_t>(i)]) * 1e-6;
    if (pitch) {
      r.pitch.time_ms.push_back(time_ms);
      r.pitch.value_mrad.push_back(value(a.pitch_rad));
    }
    if (yaw) {
      r.yaw.time_ms.push_back(time_ms);
      r.yaw.value_mrad.push_back(value(a.yaw_rad));
    }
  }
  if (r.pitch.time_ms.empty() && r.yaw.time_ms.empty()) return std::nullopt;
  std::ostringstream csv;
  lever::write_lever_csv(csv, r);
  try {
    c.csv = csv.str();
    c.record = lever::parse_lever_csv(c.csv, "fuzz.csv");
  } catch (const lever::InputError&) {
    return std::nullopt;  // the writer's own round trip is fuzz_lever_csv's business
  }
  return c;
}

}  // namespace fuzzcase
