// The building blocks of every HTML page (report/html.hpp): escaping, headline numbers, the
// document with its print CSS and sort script, and figures inlined as SVG.
#include <fmt/format.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cmath>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <unordered_map>

#include "lever/report/html.hpp"
#include "lever/report/goal_text.hpp"

#ifndef LEVER_VERSION
#error "LEVER_VERSION (the project version) is set by CMakeLists.txt"
#endif

namespace lever::html {

namespace {

// Screen: one readable column; print: A4 with 14 mm margins, figures and tables kept whole.
constexpr std::string_view kStyle = R"(
:root{color-scheme:light}
body{font-family:sans-serif;color:#222;max-width:1150px;margin:1.5em auto;padding:0 1em;line-height:1.35}
h1{font-size:1.45em;margin:.2em 0}h2{font-size:1.15em;margin:1.3em 0 .4em;border-bottom:1px solid #ccc}
.verdict{font-size:1.15em;padding:.6em .8em;border-left:6px solid #888;background:#f4f4f4}
.verdict.unexplained{border-color:#b00;background:#fbeeee}.verdict.explained{border-color:#c80}
.verdict.complete{border-color:#2a7}.headline{font-size:1.25em;margin:.4em 0}
.exceeds{color:#b00;font-weight:bold}.within{color:#275;font-weight:bold}.undecided{color:#a60;font-weight:bold}
table{border-collapse:collapse;margin:.3em 0 .8em;font-size:.92em}
th,td{border:1px solid #ccc;padding:.15em .5em;text-align:left;vertical-align:top}
td.n,th.n{text-align:right;font-variant-numeric:tabular-nums}th{background:#eee}
table.sortable th{cursor:pointer}table.sortable th:after{content:" \2195";color:#999}
tr.failed td{background:#fbeeee}.error{color:#b00}
dl.meta{display:grid;grid-template-columns:max-content auto;gap:.1em 1em;margin:.3em 0}dl.meta dt{color:#555}
dl.meta dd{margin:0}figure{margin:.6em 0}figure svg{width:100%;height:auto;display:block}
figcaption{font-size:.85em;color:#555}.small{font-size:.85em;color:#555}ul{margin:.2em 0}
@page{size:A4;margin:14mm}
@media print{body{max-width:none;margin:0;padding:0;font-size:9.5pt}figure,table,.verdict{break-inside:avoid}
h2{break-after:avoid}table.sortable th:after{content:""}a{color:inherit;text-decoration:none}}
)";

// Sorts a table.sortable by the clicked column: numbers by data-sort (else the text) as
// numbers when both parse, else as text; a second click reverses.
constexpr std::string_view kSortScript = R"(
document.querySelectorAll('table.sortable').forEach(function(t){
  t.querySelectorAll('th').forEach(function(th,i){th.addEventListener('click',function(){
    var b=t.tBodies[0],rows=Array.prototype.slice.call(b.rows),up=th.dataset.dir!=='up';
    t.querySelectorAll('th').forEach(function(h){delete h.dataset.dir;});th.dataset.dir=up?'up':'down';
    function key(r){var c=r.cells[i];return c?(c.dataset.sort!==undefined?c.dataset.sort:c.textContent):'';}
    rows.sort(function(a,b){var x=key(a),y=key(b),p=parseFloat(x),q=parseFloat(y);
      var d=(!isNaN(p)&&!isNaN(q))?p-q:(isNaN(p)&&!isNaN(q))?1:(!isNaN(p)&&isNaN(q))?-1:x.localeCompare(y);
      return up?d:-d;});
    rows.forEach(function(r){b.appendChild(r);});});});});
)";

std::string slurp(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("{}: cannot read the figure back", path.string()));
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// Every id of an SVG and every reference to one (href="#X", url(#X)) renamed PREFIX-1,
/// PREFIX-2, ... in order of first appearance: unique within the page, and the same bytes
/// however many figures cairo drew before in this process (its glyph and surface counters
/// are process-wide).
std::string renumber_ids(const std::string& svg, std::string_view prefix) {
  static constexpr std::array<std::string_view, 3> kOpen = {"id=\"", "href=\"#", "url(#"};
  std::unordered_map<std::string, std::size_t> names;
  std::string out;
  out.reserve(svg.size());
  std::size_t pos = 0;
  while (pos < svg.size()) {
    std::size_t hit = std::string::npos;
    std::string_view open;
    for (std::string_view o : kOpen) {
      const std::size_t h = svg.find(o, pos);
      if (h < hit) {
        hit = h;
        open = o;
      }
    }
    if (hit == std::string::npos) break;
    const std::size_t name_start = hit + open.size();
    const std::size_t name_end = svg.find_first_of("\")", name_start);
    if (name_end == std::string::npos) break;
    const auto [it, added] = names.try_emplace(svg.substr(name_start, name_end - name_start), names.size() + 1);
    out.append(svg, pos, name_start - pos);
    out += fmt::format("{}-{}", prefix, it->second);
    pos = name_end;
  }
  out.append(svg, pos, std::string::npos);
  return out;
}

}  // namespace

std::string escape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string number(double value, std::string_view shown, std::string_view json_key) {
  if (!std::isfinite(value)) return fmt::format("<span class=\"num\" data-json=\"{}\">–</span>", escape(json_key));
  return fmt::format("<span class=\"num\" data-json=\"{}\" data-value=\"{}\">{}</span>", escape(json_key), value,
                     escape(shown));
}

std::string goal(const GoalAssessment& g, std::string_view key) {
  const std::string k(key);
  return fmt::format(
      "<span class=\"{}\">{}</span>{} the {} mrad/s goal: P(total &gt; {:g} mrad/s) = {} (meets below {:g}, exceeds above "
      "{:g}); total {} to {} mrad/s at {:g}%",
      decision_class(g.decision), decision_word(g.decision), g.decision == GoalDecision::kUndecided ? " on" : "",
      number(g.goal_mrad_s, fmt::format("{:g}", g.goal_mrad_s), k + ".mrad_s"), g.goal_mrad_s,
      number(g.p_exceeds, probability_text(g.p_exceeds), k + ".p_exceeds"), 1.0 - g.confidence, g.confidence,
      number(g.rate_low_mrad_s, fmt::format("{:.2f}", g.rate_low_mrad_s), k + ".total_rate_interval_mrad_s.0"),
      number(g.rate_high_mrad_s, fmt::format("{:.2f}", g.rate_high_mrad_s), k + ".total_rate_interval_mrad_s.1"),
      100.0 * g.confidence);
}

std::string page(std::string_view title, std::string_view body, bool sortable) {
  std::string out = "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
  out += "<meta name=\"generator\" content=\"" + escape(generator()) + "\">\n";
  out += "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n";
  out += "<title>" + escape(title) + "</title>\n<style>" + std::string(kStyle) + "</style>\n</head>\n<body>\n";
  out += body;
  if (sortable) out += "<script>" + std::string(kSortScript) + "</script>\n";
  out += "</body>\n</html>\n";
  return out;
}

std::string inline_svg(std::string svg, std::string_view id) {
  const std::size_t start = svg.find("<svg");
  if (start == std::string::npos) throw std::runtime_error("the figure is not an SVG document");
  svg.erase(0, start);
  // Fluid size: the viewBox keeps the aspect, the page's CSS the width.
  const std::size_t tag_end = svg.find('>');
  std::string tag = svg.substr(0, tag_end);
  for (const char* attr : {" width=\"", " height=\""}) {
    const std::size_t a = tag.find(attr);
    if (a == std::string::npos) continue;
    const std::size_t e = tag.find('"', a + std::string_view(attr).size());
    tag.erase(a, e + 1 - a);
  }
  svg.replace(0, tag_end, tag + " role=\"img\"");
  return renumber_ids(svg, id);
}

std::string figure(const std::function<void(const std::filesystem::path&)>& draw, std::string_view id,
                   std::string_view caption) {
  static std::atomic<unsigned> counter{0};
  std::error_code ec;
  const std::filesystem::path tmp =
      std::filesystem::temp_directory_path(ec) / fmt::format("lever-fit-{}-{}-{}.svg", ::getpid(), id, counter++);
  std::string svg;
  try {
    draw(tmp);
    svg = slurp(tmp);
  } catch (...) {
    std::filesystem::remove(tmp, ec);
    throw;
  }
  std::filesystem::remove(tmp, ec);
  return fmt::format("<figure id=\"{}\">\n{}\n<figcaption>{}</figcaption>\n</figure>\n", escape(id),
                     inline_svg(std::move(svg), id), escape(caption));
}

std::string generator() { return std::string("lever-fit ") + LEVER_VERSION; }

}  // namespace lever::html
