#!/usr/bin/env python3
"""Writes the degenerate seed records of the numeric fuzzers (issue 14 item 4) into
tests/fuzz/corpus/fuzz_fit_numbers/ and tests/fuzz/corpus/fuzz_diagnose_numbers/, in the
byte layout documented in tests/fuzz/numeric_case.hpp. Run it after changing that layout:
    python3 tests/fuzz/make_numeric_corpus.py
"""
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))


def case(gem8=True, both=False, noise_given=False, t_max=False, loss=0, fixed=0,
         n=40, time_mode=0, dt_ns=6_790_000, start_ns=0, t_eog_us=0, channels=0,
         values=0, params=(3000, -2000, 8000, -6000, 4000, 2000), noise_u16=30000,
         seed=12345, constant_1e3=0, factor_u16=16000, tail=b""):
    flags = (1 if gem8 else 0) | (2 if both else 0) | (4 if noise_given else 0) | (8 if t_max else 0) | (loss << 4)
    out = struct.pack("<BBBB", flags, (0xC0 | fixed) if fixed else 0, n, time_mode)
    out += struct.pack("<IIi", dt_ns - 1, start_ns, t_eog_us)
    out += struct.pack("<BB", channels, values)
    out += struct.pack("<6h", *params)
    out += struct.pack("<HQiH", noise_u16, seed, constant_1e3, factor_u16)
    return out + tail


SEEDS = {
    # Issue 14's record: 7 pitch samples 1..7 mrad over 6 ms, no yaw (raw values).
    "issue14-7-pitch-samples": case(n=7, dt_ns=1_000_000, channels=1, values=2,
                                    tail=b"".join(struct.pack("<i", 1000 * k) for k in range(1, 8))),
    "one-sample-per-channel": case(n=2, channels=5),
    "all-equal-values": case(n=30, values=1, constant_1e3=1234),
    "all-equal-zero": case(n=30, values=1, constant_1e3=0),
    "constant-time-offset": case(n=40, t_eog_us=123_456_789),
    "negative-time-offset": case(n=40, t_eog_us=-2_000_000_000, start_ns=5_000_000),
    "angles-1e6-rad": case(n=40, values=3),
    "spacing-1ns": case(n=40, time_mode=2),
    "gem8-like": case(n=40, noise_u16=49000),
    "gem7-like-both-methods": case(gem8=False, both=True, n=40, noise_u16=49000),
    "eight-samples": case(n=4),
    "exact-model": case(n=40, noise_u16=0),
    "fixed-huber-given-noise": case(fixed=0b110000, loss=1, noise_given=True, n=30),
    "cauchy-t-max": case(loss=2, t_max=True, n=60, dt_ns=3_000_000),
    "pitch-only-short": case(n=12, channels=1, dt_ns=500_000),
    "yaw-only-long-spacing": case(n=10, channels=2, dt_ns=19_000_000),
    "alternating-channels": case(n=40, channels=4),
}

for target in ("fuzz_fit_numbers", "fuzz_diagnose_numbers"):
    folder = os.path.join(HERE, "corpus", target)
    os.makedirs(folder, exist_ok=True)
    for name, data in SEEDS.items():
        with open(os.path.join(folder, name + ".bin"), "wb") as f:
            f.write(data)
