#!/usr/bin/env python3
"""Opens every kind of lever-fit HTML page in headless Chromium (docs/html.md, "Checked in a
browser"): a fit, a diagnose with an `unexplained` verdict, a plan sweep, a 100-flight batch
with one failed flight (its first per-flight page is read for its numbers only: a fit page
like the first), and the page of a 100,000-sample record. For each page:

- the browser logs no console message (an error, a failed load, a script exception);
- every number the page marks with data-json equals the number at that key of the command's
  --json output, and is shown rounded from it; the headline keys are there;
- the page loads nothing from outside (no URL in src, href or CSS url());
- the screenshot is not blank where a figure is (pixel spread inside its box, compared with
  an empty stretch of the same screenshot);
- the batch page's failed flight shows its one-line error.

The sizes and the load times measured in the browser are printed (docs/performance.md), never
asserted. Usage: browser_check.py BUILD_DIR [--keep DIR]; exit 0 when every check passes.
"""

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from html.parser import HTMLParser

from PIL import Image, ImageStat

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WINDOW = (1200, 9000)  # tall enough that every figure is inside the screenshot
# Injected into a copy of the page (never into the page itself): when the page has loaded,
# the load time and the box of every figure's SVG are written into the DOM that is dumped.
PROBE = """<script>addEventListener('load',function(){var b=document.body;
b.setAttribute('data-probe-load-ms',String(performance.now()));
var f=[];document.querySelectorAll('figure svg').forEach(function(s){var r=s.getBoundingClientRect();
f.push([r.left+window.scrollX,r.top+window.scrollY,r.width,r.height]);});
b.setAttribute('data-probe-figures',JSON.stringify(f));
var t=document.querySelector('table.sortable');if(t){t.tHead.rows[0].cells[5].click();
b.setAttribute('data-probe-sorted',JSON.stringify(Array.prototype.map.call(t.tBodies[0].rows,
function(r){return r.cells[5].dataset.sort;})));}});</script>"""


class Checks:
    def __init__(self):
        self.passed = 0
        self.failed = 0

    def check(self, ok, what):
        if ok:
            self.passed += 1
        else:
            self.failed += 1
            print(f"FAILED: {what}")
        return ok


def run(cmd, ok_codes=(0,), **kw):
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if p.returncode not in ok_codes:
        raise SystemExit(f"browser_check: {' '.join(cmd)} exited {p.returncode}: {p.stderr.strip()}")
    return p


class NumberParser(HTMLParser):
    """Elements with data-json: (key, data-value, shown text); and every external reference."""

    def __init__(self):
        super().__init__()
        self.numbers = []
        self.texts = {}
        self.external = []
        self._open = []  # [key, value, text] of data-json elements being read

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for name in ("src", "href"):
            v = a.get(name) or ""
            if re.match(r"^\s*([a-z][a-z0-9+.-]*:|//)", v, re.I) and not v.startswith("#"):
                self.external.append(f"<{tag} {name}={v}>")
        if "data-json" in a:
            self._open.append([a["data-json"], a.get("data-value"), a.get("data-text"), ""])
        elif self._open:
            self._open.append(None)

    def handle_endtag(self, tag):
        if not self._open:
            return
        top = self._open.pop()
        if top is not None:
            key, value, text_attr, text = top
            if text_attr is not None:
                self.texts[key] = text_attr
            else:
                self.numbers.append((key, value, text.strip()))

    def handle_data(self, data):
        for e in self._open:
            if e is not None:
                e[3] += data


def json_at(doc, key):
    node = doc
    for part in key.split("."):
        if isinstance(node, list):
            node = node[int(part)]
        else:
            node = node[part]
    return node


def shown_matches(value, shown):
    """True when `shown` is `value` rounded to the digits shown (fixed or significant)."""
    try:
        s = float(shown.replace("−", "-"))
    except ValueError:
        return False
    digits = shown.split("e")[0]
    decimals = len(digits.split(".")[1]) if "." in digits else 0
    exp = int(shown.split("e")[1]) if "e" in shown else 0
    half = 0.5 * 10.0 ** (exp - decimals) * (1 + 1e-9)
    return abs(s - value) <= half + 1e-12 * abs(value)


def open_in_browser(page, work):
    """Dumped DOM (of the probed copy), console lines, screenshot path, browser seconds."""
    with open(page, encoding="utf-8") as f:
        text = f.read()
    probe = os.path.join(work, "probe-" + os.path.basename(page))
    with open(probe, "w", encoding="utf-8") as f:
        f.write(text.replace("</body>", PROBE + "</body>"))
    shot = probe[:-5] + ".png"
    cmd = ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-extensions", "--hide-scrollbars", f"--user-data-dir={work}/profile",
           "--enable-logging=stderr", "--v=0", f"--window-size={WINDOW[0]},{WINDOW[1]}",
           f"--screenshot={shot}", "--dump-dom", "file://" + probe]
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    seconds = time.monotonic() - t0
    console = [l for l in p.stderr.splitlines() if ":CONSOLE" in l or "Uncaught" in l]
    return p.stdout, console, shot, seconds


def not_blank(shot, box, checks, name):
    img = Image.open(shot).convert("L")
    x, y, w, h = (int(round(v)) for v in box)
    if not checks.check(w > 200 and h > 100 and y + h <= img.height, f"{name}: figure box {box} inside the screenshot"):
        return 0.0
    region = img.crop((x, y, x + w, min(y + h, img.height)))
    spread = ImageStat.Stat(region).stddev[0]
    inked = sum(region.histogram()[:200]) / max(1, region.width * region.height)
    # The same-size stretch right of the page's column is empty: the blank to compare with.
    blank = ImageStat.Stat(img.crop((img.width - 20, y, img.width, min(y + h, img.height)))).stddev[0]
    checks.check(spread > 10 * (blank + 0.5) and inked > 0.005,
                 f"{name}: figure not blank (pixel spread {spread:.1f} vs blank {blank:.1f}, inked {inked:.3%})")
    return spread


def check_page(name, page, doc, headline, checks, work, report, browser=True):
    """With browser=False only the page's own text is read (a kind of page opened already)."""
    size = os.path.getsize(page)
    with open(page, encoding="utf-8") as f:
        source = f.read()
    dom, console, shot, seconds = open_in_browser(page, work) if browser else (source, [], None, 0.0)
    checks.check(not console, f"{name}: console messages: {console[:3]}")
    parser = NumberParser()
    parser.feed(dom)
    checks.check(not parser.external, f"{name}: external references {parser.external[:3]}")
    css_urls = [u for u in re.findall(r"url\(\s*['\"]?([^)'\"]*)", source) if not u.startswith("#")]
    checks.check(not css_urls, f"{name}: url() outside the page: {css_urls[:3]}")
    seen = {k for k, _, _ in parser.numbers} | set(parser.texts)
    for key in headline:
        checks.check(key in seen, f"{name}: headline {key} in the DOM")
    bad = 0
    for key, value, shown in parser.numbers:
        try:
            expected = json_at(doc, key)
        except (KeyError, IndexError, ValueError, TypeError):
            bad += not checks.check(False, f"{name}: {key} is not a key of the JSON")
            continue
        if value is None:
            bad += not checks.check(expected is None or (isinstance(expected, float) and not math.isfinite(expected)),
                                    f"{name}: {key} has no value on the page but {expected} in the JSON")
            continue
        bad += not checks.check(float(value) == float(expected), f"{name}: {key} = {value} on the page, {expected} in the JSON")
        bad += not checks.check(shown_matches(float(expected), shown), f"{name}: {key} shown as '{shown}' for {expected}")
    for key, text in parser.texts.items():
        checks.check(json_at(doc, key) == text, f"{name}: {key} '{text}' vs '{json_at(doc, key)}'")
    m = re.search(r'data-probe-figures="([^"]*)"', dom)
    boxes = json.loads(m.group(1).replace("&quot;", '"')) if m else []
    load = re.search(r'data-probe-load-ms="([^"]*)"', dom)
    checks.check(load is not None or not browser, f"{name}: the page finished loading")
    for i, box in enumerate(boxes):
        not_blank(shot, box, checks, f"{name} figure {i + 1}")
    report.append(f"{name:<16} {size / 1e6:6.3f} MB  {len(parser.numbers):4d} numbers checked  {len(boxes)} figure(s)  "
                  f"load {float(load.group(1)) if load else float('nan'):7.0f} ms in the browser, "
                  f"{seconds:5.1f} s with its start")
    return dom, boxes


def add_line(csv_in, csv_out, hz, amp_mrad):
    """The record with a sinusoid of `hz` added to both channels: a line outside the model."""
    with open(csv_in) as f, open(csv_out, "w") as g:
        for line in f:
            cells = line.rstrip("\n").split(",")
            if line.startswith("#") or not re.match(r"^-?[0-9.]", cells[0]):
                g.write(line)
                continue
            t = float(cells[0]) / 1000.0
            out = [cells[0]] + [f"{float(c) + amp_mrad * math.sin(2 * math.pi * hz * t + k):.5f}" if c else ""
                                for k, c in enumerate(cells[1:])]
            g.write(",".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("build")
    ap.add_argument("--keep", help="write the pages here and keep them")
    a = ap.parse_args()
    fit = os.path.join(a.build, "lever-fit")
    sim = os.path.join(a.build, "lever-sim")
    if shutil.which("chromium") is None:
        raise SystemExit("browser_check: chromium is not installed (tools/setup-deps.sh installs it)")
    work = a.keep or tempfile.mkdtemp(prefix="lever-browser-")
    os.makedirs(work, exist_ok=True)
    checks, report = Checks(), []
    gem8 = os.path.join(ROOT, "datasets", "gem8", "lever.csv")

    # 1. A fit.
    page = os.path.join(work, "fit.html")
    doc = json.loads(run([fit, gem8, "--json", "--html", page]).stdout)
    check_page("fit", page, doc, ["mallaunch.rate_mrad_s.value", "mallaunch.rate_mrad_s.sigma",
                                  "estimates.theta_rate_n0_mrad_s.value", "estimates.psi_rate_n0_mrad_s.value"],
               checks, work, report)

    # 2. A diagnose whose verdict is unexplained: a 246.7 Hz line no catalog effect makes.
    clean, lined = os.path.join(work, "clean.csv"), os.path.join(work, "line.csv")
    run([sim, "--rocket", "gem8", "--dt-ms", "1", "--t-end-ms", "250", "--noise-mrad", "0.05", "--seed", "7",
         "--pitch-rate0-mrad-s", "-387", "--yaw-rate0-mrad-s", "128.5", "-o", clean])
    add_line(clean, lined, 246.7, 0.3)
    page = os.path.join(work, "diagnose.html")
    doc = json.loads(run([fit, "diagnose", lined, "--rocket", "gem8", "--noise-mrad", "0.05", "--json",
                          "--html", page]).stdout)
    checks.check(doc["verdict"] == "unexplained", f"diagnose: verdict {doc['verdict']} (expected unexplained)")
    dom, _ = check_page("diagnose", page, doc, ["verdict", "mallaunch.total_rate_mrad_s.value", "steps.0.bic",
                                                 "unexplained.lines.0.frequency_hz"], checks, work, report)
    checks.check("246." in dom or "247." in dom, "diagnose: the unexplained line's frequency on the page")

    # 3. A plan sweep.
    page = os.path.join(work, "plan.html")
    doc = json.loads(run([fit, "plan", "--sweep", "rate=100:5000:8", "--target-sigma-mrad-s", "1", "--json",
                          "--html", page]).stdout)
    check_page("plan", page, doc, ["sigma.mallaunch_rate_mrad_s", "sweep.0.mallaunch_sigma_mrad_s",
                                   "detection_limits.joint_stiffness.value"], checks, work, report)

    # 4. A 100-flight batch with one failed flight, with per-flight pages.
    archive = os.path.join(work, "archive")
    os.makedirs(archive, exist_ok=True)
    for i in range(99):
        run([sim, "--rocket", "gem8", "--dt-ms", "5", "--t-end-ms", "250", "--noise-mrad", "0.1",
             "--seed", str(i + 1), "--flight", f"F{i + 1:03d}", "--pitch-rate0-mrad-s", str(-400 + 8 * i),
             "--yaw-rate0-mrad-s", str(20 + 3 * i), "-o", os.path.join(archive, f"f{i + 1:03d}.csv")])
    with open(os.path.join(archive, "f100.csv"), "w") as f:
        f.write("# rocket: gem8\n# t_eog_ms: 0\ntime_ms,pitch_mrad,yaw_mrad\n0,1,2\n5,abc,3\n")
    page = os.path.join(work, "batch.html")
    out = os.path.join(work, "refit")
    run([fit, "batch", archive, "-o", out, "--jobs", "2", "--progress", "none", "--html", page,
         "--html-per-flight"], ok_codes=(5,))
    with open(os.path.join(out, "results.jsonl")) as f:
        results = [json.loads(l) for l in f if l.strip()]
    failed = [r for r in results if r["status"] != "ok"]
    decisions = [r["report"]["mallaunch"]["goal"]["decision"] for r in results if r["status"] == "ok"]
    doc = {"results": results, "count": {"flights": len(results), "ok": len(results) - len(failed),
                                         "failed": len(failed), "meets": decisions.count("meets"),
                                         "exceeds": decisions.count("exceeds"),
                                         "undecided": decisions.count("undecided")}}
    checks.check(len(results) == 100 and len(failed) == 1, f"batch: 100 flights, 1 failed ({len(results)}, {len(failed)})")
    dom, _ = check_page("batch", page, doc, ["count.flights", "count.failed", "results.0.report.mallaunch.rate_mrad_s.value",
                                             "results.98.report.mallaunch.rate_mrad_s.value"], checks, work, report)
    m = re.search(r'data-probe-sorted="([^"]*)"', dom)
    col = json.loads(m.group(1).replace("&quot;", '"')) if m else []
    numbers = [float(v) for v in col if v]
    checks.check(len(col) == 100 and numbers == sorted(numbers) and all(v == "" for v in col[len(numbers):]),
                 "batch: a click on the rate column sorts the rows by it (failed flight last)")
    for r in failed:
        err = r["error"].replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
        checks.check(err in dom, f"batch: the failed flight's error '{r['error']}' on the page")
    links = re.findall(r'href="(batch-flights/[^"]+)"', dom)
    checks.check(len(links) == 99, f"batch: 99 links to per-flight pages ({len(links)})")
    first_links = [l for l in links if os.path.basename(l).startswith("0001-")]  # rows are sorted by now
    if checks.check(len(first_links) == 1, "batch: the first flight's page is linked"):
        flight_page = os.path.join(work, first_links[0])
        first = results[0]["report"]
        # A fit page like the one opened above: its numbers are checked against the batch's result.
        check_page("batch flight 1", flight_page, first, ["mallaunch.rate_mrad_s.value"], checks, work, report,
                   browser=False)

    # 5. A 100,000-sample record: decimated drawing, every sample fitted.
    big = os.path.join(work, "big.csv")
    run([sim, "--rocket", "gem8", "--dt-ms", "0.0025", "--t-end-ms", "249.9975", "--noise-mrad", "0.1",
         "--pitch-rate0-mrad-s", "-387", "--yaw-rate0-mrad-s", "128.5", "-o", big])
    page = os.path.join(work, "big.html")
    doc = json.loads(run([fit, big, "--json", "--html", page]).stdout)
    checks.check(doc["input"]["pitch_samples"] == 100000, f"big: {doc['input']['pitch_samples']} samples per channel")
    checks.check(os.path.getsize(page) < 2e6, f"big: page {os.path.getsize(page)} bytes < 2 MB")
    check_page("100k record", page, doc, ["mallaunch.rate_mrad_s.value"], checks, work, report)

    print("\n".join(report))
    if not a.keep:
        shutil.rmtree(work, ignore_errors=True)
    print(f"browser check: {checks.passed} passed, {checks.failed} failed")
    return 0 if checks.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
