#!/usr/bin/python3
"""Compare two lever-fit builds number by number on the shipped GEM 8 files.

    tools/compare-json.py BASELINE_LEVER_FIT NEW_LEVER_FIT [--tol 1e-9] [--repo DIR]

Runs both binaries on datasets/gem8/lever.csv and lever-graphical.csv in the six
configurations of docs/performance.md ("Results unchanged": default, noise given, huber:0.3,
--fix alpha_z, yaw only, --t-max-ms 100), with --json and without (the table). Every number of
the JSON is compared by relative difference |a - b| / max(|a|, |b|); strings, booleans, keys and
list lengths must be equal, except the keys named with --allow-string (their values are printed).
Prints the worst relative difference per configuration and overall, and whether the tables are
byte-identical; exits 1 when a number differs by more than --tol or anything else differs.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

CONFIGS = [
    ("default", []),
    ("noise given", ["--pitch-noise-mrad", "0.1", "--yaw-noise-mrad", "0.1"]),
    ("huber:0.3", ["--loss", "huber:0.3"]),
    ("fix alpha_z", ["--fix", "alpha_z=3.214"]),
    ("yaw only", None),  # the file with its pitch column emptied
    ("t-max-ms 100", ["--t-max-ms", "100"]),
]


def yaw_only_copy(src, tmp):
    """The record with every pitch value removed (same folder depth, so '# rocket: ../gem8.toml'
    still resolves: the rocket file is copied beside the temporary folder)."""
    sub = os.path.join(tmp, "gem8")
    os.makedirs(sub, exist_ok=True)
    rocket = os.path.join(os.path.dirname(os.path.dirname(src)), "gem8.toml")
    if os.path.exists(rocket):
        shutil.copy(rocket, os.path.join(tmp, "gem8.toml"))
    out = os.path.join(sub, "yaw-only-" + os.path.basename(src))
    with open(src) as f, open(out, "w") as g:
        header_seen = False
        for line in f:
            if line.startswith("#") or not line.strip():
                g.write(line)
                continue
            cols = line.rstrip("\n").split(",")
            if not header_seen:
                header_seen = True
                pitch = [i for i, c in enumerate(cols) if c.startswith("pitch")]
                g.write(line)
                continue
            for i in pitch:
                cols[i] = ""
            if all(c == "" for k, c in enumerate(cols) if k != 0):
                continue  # a row with neither channel
            g.write(",".join(cols) + "\n")
    return out


def run(binary, args):
    p = subprocess.run([binary] + args, capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def walk(a, b, path, out):
    """Collect (relative difference, path) for numbers and mismatch messages for the rest."""
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None or isinstance(a, str):
        if a != b:
            out["other"].append(f"{path}: {a!r} != {b!r}")
        return
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        scale = max(abs(a), abs(b))
        rel = 0.0 if scale == 0 else abs(a - b) / scale
        out["numbers"] += 1
        if rel > out["worst"][0]:
            out["worst"] = (rel, path, a, b)
        return
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            out["other"].append(f"{path}: keys differ: {sorted(set(a) ^ set(b))}")
        for k in a:
            if k in b:
                walk(a[k], b[k], f"{path}.{k}", out)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out["other"].append(f"{path}: lengths {len(a)} != {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", out)
        return
    out["other"].append(f"{path}: types {type(a).__name__} != {type(b).__name__}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("baseline")
    ap.add_argument("new")
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--repo", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    ap.add_argument("--allow-string", action="append", default=[],
                    help="JSON key whose string value may differ (printed), e.g. covariance_algorithm")
    opt = ap.parse_args()
    files = [os.path.join(opt.repo, "datasets", "gem8", f) for f in ("lever.csv", "lever-graphical.csv")]
    failed = False
    overall = (0.0, "", 0, 0)
    with tempfile.TemporaryDirectory() as tmp:
        for src in files:
            for name, extra in CONFIGS:
                data = yaw_only_copy(src, tmp) if extra is None else src
                args = [data] + (extra or [])
                rc_a, ja, ea = run(opt.baseline, args + ["--json"])
                rc_b, jb, eb = run(opt.new, args + ["--json"])
                _, ta, _ = run(opt.baseline, args)
                _, tb, _ = run(opt.new, args)
                label = f"{os.path.basename(src)} / {name}"
                if rc_a != rc_b or ea != eb:
                    print(f"{label}: exit {rc_a} vs {rc_b}, stderr {ea.strip()!r} vs {eb.strip()!r}")
                    failed = True
                    continue
                if rc_a != 0:
                    print(f"{label}: both exit {rc_a} (same message)")
                    continue
                out = {"numbers": 0, "worst": (0.0, "", 0, 0), "other": []}
                walk(json.loads(ja), json.loads(jb), "$", out)
                allowed = [m for m in out["other"] if any(f".{k}:" in m for k in opt.allow_string)]
                other = [m for m in out["other"] if m not in allowed]
                rel, path, a, b = out["worst"]
                table = "table identical" if ta == tb else "TABLE DIFFERS"
                json_bytes = "JSON bytes identical" if ja == jb else "JSON bytes differ"
                print(f"{label}: {out['numbers']} numbers, max rel diff {rel:.3g} at {path} ({a!r} vs {b!r}); "
                      f"{table}; {json_bytes}")
                for m in allowed:
                    print(f"    allowed: {m}")
                for m in other:
                    print(f"    DIFFERS: {m}")
                if ta != tb:
                    import difflib
                    for line in difflib.unified_diff(ta.splitlines(), tb.splitlines(), lineterm="", n=0):
                        print("    " + line)
                if rel > overall[0]:
                    overall = (rel, f"{label} {path}", a, b)
                if rel > opt.tol or other or ta != tb:
                    failed = True
    print(f"overall max relative difference {overall[0]:.3g} ({overall[1]}); tolerance {opt.tol:g}: "
          f"{'FAIL' if failed else 'ok'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
