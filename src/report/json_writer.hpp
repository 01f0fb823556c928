#pragma once
// The two writers of the report's JSON (private to src/report): JsonText writes the bytes of
// nlohmann's dump() directly, JsonTree builds the nlohmann::ordered_json tree. Both have the
// same small interface (begin_object/end_object, begin_array/end_array, key, any_key, null,
// boolean, number, integer, unsigned_integer, string, optional_number, strings, numbers), so
// that src/report/report_json.cpp writes each part of the schema once, as a function template
// over the writer, and both outputs follow from it.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace lever::detail {
// Internal linkage: this header is included by report_json.cpp alone, and as that file's own
// classes (as they were) GCC inlines the writers' small members into the schema templates;
// with external linkage json_text took 6% longer (string append/_M_replace_aux calls).
namespace {

/// Thrown by JsonText for a string that is not valid UTF-8: the caller falls back to the tree,
/// so that dump()'s exception or replacement stays nlohmann's.
struct NotUtf8 {};

/// The calls both writers make of their own primitives (CRTP: W is the writer).
template <class W>
class WriterComposites {
 public:
  void optional_number(const std::optional<double>& v) { v ? self().number(*v) : self().null(); }

  template <typename Range>
  void strings(const Range& v) {
    self().begin_array();
    for (const auto& s : v) self().string(s);
    self().end_array();
  }

 private:
  W& self() { return static_cast<W&>(*this); }
};

/// JSON text in dump(2)'s layout ("{", newline, two spaces per level, `"key": `, ",\n" between
/// members, empty containers as {} and []) or, not pretty, dump(-1)'s (no whitespace at all).
class JsonText : public WriterComposites<JsonText> {
 public:
  JsonText(std::string& out, bool pretty) : out_(out), pretty_(pretty) {}

  void begin_object() { open('{'); }
  void end_object() { close('}'); }
  void begin_array() { open('['); }
  void end_array() { close(']'); }

  /// A key that is one of this file's own identifiers (ASCII letters, digits, '_'): written
  /// without the escaping scan, which was a tenth of the text's cost. tests/test_report.cpp
  /// compares every key with dump()'s.
  JsonText& key(std::string_view k) {
    item();
    out_ += '"';
    out_ += k;
    out_ += pretty_ ? std::string_view("\": ") : std::string_view("\":");
    after_key_ = true;
    return *this;
  }
  /// A key from elsewhere, escaped as a string.
  JsonText& any_key(std::string_view k) {
    item();
    string_literal(k);
    out_ += pretty_ ? std::string_view(": ") : std::string_view(":");
    after_key_ = true;
    return *this;
  }
  void null() {
    item();
    out_ += "null";
  }
  void boolean(bool b) {
    item();
    out_ += b ? "true" : "false";
  }
  void number(double v) {
    item();
    if (!std::isfinite(v)) {
      out_ += "null";
      return;
    }
    std::array<char, 64> buf{};
    char* end = nlohmann::detail::to_chars(buf.data(), buf.data() + buf.size(), v);
    out_.append(buf.data(), end);
  }
  void integer(long long v) {
    item();
    const fmt::format_int text(v);
    out_.append(text.data(), text.size());
  }
  void unsigned_integer(unsigned long long v) {
    item();
    const fmt::format_int text(v);
    out_.append(text.data(), text.size());
  }
  void string(std::string_view s) {
    item();
    string_literal(s);
  }
  void numbers(const std::vector<double>& v) {
    begin_array();
    for (double x : v) number(x);
    end_array();
  }

 private:
  void open(char c) {
    item();
    out_ += c;
    // The report's own nesting is at most 5 deep; deeper would be a bug in report_json.cpp.
    if (depth_ == empty_.size()) throw std::logic_error("JsonText: nesting too deep");
    empty_[depth_++] = true;
  }
  void close(char c) {
    const bool empty = empty_[--depth_];
    if (!empty && pretty_) {
      out_ += '\n';
      out_.append(2 * depth_, ' ');
    }
    out_ += c;
  }
  /// Before a value or a key: nothing after a key, else the separator (and the indentation).
  void item() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (depth_ == 0) return;  // the root
    bool& first = empty_[depth_ - 1];
    if (pretty_) {
      out_ += first ? std::string_view("\n") : std::string_view(",\n");
      out_.append(2 * depth_, ' ');
    } else if (!first) {
      out_ += ',';
    }
    first = false;
  }
  /// nlohmann's escaping with ensure_ascii = false: ", \ and the control characters.
  void string_literal(std::string_view s) {
    out_ += '"';
    // Keys, units and most paths are printable ASCII: copied as they are.
    const bool plain = std::all_of(s.begin(), s.end(), [](char ch) {
      const auto c = static_cast<unsigned char>(ch);
      return c >= 0x20 && c < 0x80 && c != '"' && c != '\\';
    });
    if (plain) {
      out_ += s;
    } else {
      escaped(s);
    }
    out_ += '"';
  }
  void escaped(std::string_view s) {
    check_utf8(s);
    for (const char ch : s) {
      const auto c = static_cast<unsigned char>(ch);
      switch (c) {
        case '"': out_ += "\\\""; break;
        case '\\': out_ += "\\\\"; break;
        case '\b': out_ += "\\b"; break;
        case '\f': out_ += "\\f"; break;
        case '\n': out_ += "\\n"; break;
        case '\r': out_ += "\\r"; break;
        case '\t': out_ += "\\t"; break;
        default:
          if (c <= 0x1F) {
            out_ += fmt::format("\\u{:04x}", static_cast<unsigned>(c));
          } else {
            out_ += ch;
          }
      }
    }
  }
  /// RFC 3629 UTF-8 (no overlong forms, no surrogates, at most U+10FFFF), as nlohmann decodes.
  static void check_utf8(std::string_view s) {
    std::size_t i = 0;
    const std::size_t n = s.size();
    while (i < n) {
      const auto c = static_cast<unsigned char>(s[i]);
      if (c < 0x80) {
        ++i;
        continue;
      }
      int len = 0;
      unsigned lo = 0x80, hi = 0xBF;  // range of the second byte
      if (c >= 0xC2 && c <= 0xDF) {
        len = 2;
      } else if (c >= 0xE0 && c <= 0xEF) {
        len = 3;
        if (c == 0xE0) lo = 0xA0;
        if (c == 0xED) hi = 0x9F;
      } else if (c >= 0xF0 && c <= 0xF4) {
        len = 4;
        if (c == 0xF0) lo = 0x90;
        if (c == 0xF4) hi = 0x8F;
      } else {
        throw NotUtf8{};
      }
      if (i + static_cast<std::size_t>(len) > n) throw NotUtf8{};
      const auto c1 = static_cast<unsigned char>(s[i + 1]);
      if (c1 < lo || c1 > hi) throw NotUtf8{};
      for (int k = 2; k < len; ++k) {
        const auto ck = static_cast<unsigned char>(s[i + static_cast<std::size_t>(k)]);
        if (ck < 0x80 || ck > 0xBF) throw NotUtf8{};
      }
      i += static_cast<std::size_t>(len);
    }
  }

  std::string& out_;
  bool pretty_;
  std::array<bool, 8> empty_{};  // per open container: nothing written in it yet
  std::size_t depth_ = 0;
  bool after_key_ = false;
};

/// The same calls as JsonText, building the nlohmann tree (to_json: Python's as_dict, and the
/// text of a report with a string that is not UTF-8). A stack of the open containers: a value
/// goes into the innermost one, under the last key when that is an object. A key written twice
/// in one object keeps its first place and takes the last value (operator[]).
class JsonTree : public WriterComposites<JsonTree> {
 public:
  using json = nlohmann::ordered_json;

  explicit JsonTree(json& root) : root_(root) {}

  void begin_object() { open(json::object()); }
  void end_object() { stack_.pop_back(); }
  void begin_array() { open(json::array()); }
  void end_array() { stack_.pop_back(); }

  JsonTree& key(std::string_view k) {
    key_.assign(k);
    return *this;
  }
  JsonTree& any_key(std::string_view k) { return key(k); }
  void null() { put(json(nullptr)); }
  void boolean(bool b) { put(json(b)); }
  /// Non-finite as null (JSON has no NaN), as JsonText writes it.
  void number(double v) { put(std::isfinite(v) ? json(v) : json(nullptr)); }
  void integer(long long v) { put(json(v)); }
  void unsigned_integer(unsigned long long v) { put(json(v)); }
  void string(std::string_view s) { put(json(std::string(s))); }
  /// The values as they are: a NaN or an infinity stays a float in the tree (Python's as_dict
  /// has always seen them so); dump() writes it as null, as JsonText does.
  void numbers(const std::vector<double>& v) { put(json(v)); }

 private:
  json& put(json v) {
    if (stack_.empty()) {
      root_ = std::move(v);
      return root_;
    }
    json& top = *stack_.back();
    if (top.is_object()) {
      json& slot = top[key_];
      slot = std::move(v);
      return slot;
    }
    top.push_back(std::move(v));
    return top.back();
  }
  /// A container is filled only while it is the innermost one, so the pointers to its parents
  /// stay valid (nothing is added to a parent before its child is closed).
  void open(json container) { stack_.push_back(&put(std::move(container))); }

  json& root_;
  std::vector<json*> stack_;
  std::string key_;
};

}  // namespace
}  // namespace lever::detail
