#!/usr/bin/python3
"""Compare two outputs of build/diagnose_matrix_dump (the diagnose acceptance matrix, one
line per fitted parameter): the same effects must be named on every flight and every
parameter of every step must agree within LIMIT sigma (default 0.1).

usage: tools/compare-diagnose.py BEFORE.txt AFTER.txt [LIMIT]
Prints one line per flight and the largest difference; exit 1 when any flight differs."""
import sys


def parse(path):
    flights, cur = {}, None
    with open(path) as f:
        for line in f:
            w = line.split()
            if not w:
                continue
            if w[0] == "flight":
                cur = {"found": w[3], "params": {}, "rss": {}}
                flights[w[1]] = cur
            elif w[0] == "step":
                cur["rss"][int(w[1])] = float(w[3])
            elif w[0] == "param":
                cur["params"][(int(w[1]), w[2])] = (float(w[3]), float(w[4]))
    return flights


def main():
    before, after = parse(sys.argv[1]), parse(sys.argv[2])
    limit = float(sys.argv[3]) if len(sys.argv) > 3 else 0.1
    bad, worst = 0, (0.0, "")
    for name, b in before.items():
        a = after.get(name)
        if a is None:
            print(f"{name}: missing in {sys.argv[2]}")
            bad += 1
            continue
        if a["found"] != b["found"] or a["params"].keys() != b["params"].keys():
            print(f"{name}: found {b['found']} before, {a['found']} after")
            bad += 1
            continue
        dev, where = 0.0, ""
        for key, (vb, sb) in b["params"].items():
            va, sa = a["params"][key]
            d = abs(va - vb) / sb if sb > 0 else (0.0 if va == vb else float("inf"))
            if d > dev:
                dev, where = d, f"step {key[0]} {key[1]}: {vb:.9g} -> {va:.9g} (sigma {sb:.3g}, now {sa:.3g})"
        ok = dev <= limit
        bad += 0 if ok else 1
        print(f"{name}: {b['found']} both; largest change {dev:.2e} sigma {'ok' if ok else 'TOO LARGE'} {where}")
        if dev > worst[0]:
            worst = (dev, name)
    print(f"{len(before)} flights, {bad} differ; largest change {worst[0]:.2e} sigma ({worst[1]})")
    sys.exit(1 if bad else 0)


main()
