// A minimal streaming JSON writer for the small result files the system layer emits
// (summary.json, cameras.json, the last stdout line of the evaluation tools). No JSON library is
// part of the dependency set, and these files only need objects, arrays, strings and numbers.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace geogs::system {

/// Escapes a string for a JSON string literal (RFC 8259: quote, backslash, control characters).
inline std::string jsonEscape(const std::string& s) {
  std::string out;
  out.reserve(s.size() + 2);
  for (unsigned char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", c);
          out += buf;
        } else {
          out += static_cast<char>(c);
        }
    }
  }
  return out;
}

/// Builds one JSON value incrementally: beginObject()/key()/value()/endObject() etc. Commas are
/// inserted automatically. Non-finite numbers become null (JSON has no NaN/Inf).
class JsonWriter {
 public:
  explicit JsonWriter(bool pretty = false) : pretty_(pretty) {}

  JsonWriter& beginObject() { open('{'); return *this; }
  JsonWriter& endObject() { close('}'); return *this; }
  JsonWriter& beginArray() { open('['); return *this; }
  JsonWriter& endArray() { close(']'); return *this; }

  JsonWriter& key(const std::string& k) {
    separator();
    os_ << '"' << jsonEscape(k) << "\":";
    if (pretty_) os_ << ' ';
    after_key_ = true;
    return *this;
  }
  JsonWriter& value(const std::string& s) { separator(); os_ << '"' << jsonEscape(s) << '"'; return *this; }
  JsonWriter& value(const char* s) { return value(std::string(s)); }
  JsonWriter& value(bool b) { separator(); os_ << (b ? "true" : "false"); return *this; }
  JsonWriter& value(double d) {
    separator();
    if (!std::isfinite(d)) {
      os_ << "null";
    } else {
      char buf[32];
      std::snprintf(buf, sizeof(buf), "%.10g", d);  // 10 significant digits: exact enough for metrics
      os_ << buf;
    }
    return *this;
  }
  JsonWriter& value(float f) { return value(static_cast<double>(f)); }
  JsonWriter& value(int i) { separator(); os_ << i; return *this; }
  JsonWriter& value(long i) { separator(); os_ << i; return *this; }
  JsonWriter& value(long long i) { separator(); os_ << i; return *this; }
  JsonWriter& value(unsigned i) { separator(); os_ << i; return *this; }
  JsonWriter& value(unsigned long i) { separator(); os_ << i; return *this; }
  JsonWriter& value(unsigned long long i) { separator(); os_ << i; return *this; }
  JsonWriter& null() { separator(); os_ << "null"; return *this; }
  template <typename V>
  JsonWriter& field(const std::string& k, const V& v) { key(k); return value(v); }
  template <typename V>
  JsonWriter& array(const std::string& k, const std::vector<V>& values) {
    key(k);
    beginArray();
    for (const V& v : values) value(v);
    return endArray();
  }

  std::string str() const { return os_.str(); }

 private:
  void separator() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (!first_.empty()) {
      if (!first_.back()) os_ << ',';
      first_.back() = false;
      newline();
    }
  }
  void open(char c) {
    separator();
    os_ << c;
    first_.push_back(true);
  }
  void close(char c) {
    bool empty = first_.empty() || first_.back();
    if (!first_.empty()) first_.pop_back();
    if (!empty) newline();
    os_ << c;
  }
  void newline() {
    if (!pretty_) return;
    os_ << '\n' << std::string(2 * first_.size(), ' ');
  }
  bool pretty_;
  bool after_key_ = false;
  std::vector<bool> first_;  // per open container: no element written yet
  std::ostringstream os_;
};

}  // namespace geogs::system

namespace geogs::system {

/// Reads the string value of a top-level `"key": "value"` pair from JSON text that this project
/// wrote (summary.json: flat object, escaped with jsonEscape). Not a general JSON parser: it is
/// only used to find the dataset format and camera file of a finished run. nullopt if absent.
inline std::optional<std::string> jsonStringField(const std::string& text, const std::string& key) {
  const std::string pattern = "\"" + jsonEscape(key) + "\":";
  size_t p = text.find(pattern);
  if (p == std::string::npos) return std::nullopt;
  p += pattern.size();
  while (p < text.size() && (text[p] == ' ' || text[p] == '\n' || text[p] == '\t')) ++p;
  if (p >= text.size() || text[p] != '"') return std::nullopt;
  std::string out;
  for (++p; p < text.size() && text[p] != '"'; ++p) {
    if (text[p] == '\\' && p + 1 < text.size()) {
      const char e = text[++p];
      out += e == 'n' ? '\n' : (e == 't' ? '\t' : (e == 'r' ? '\r' : e));
    } else {
      out += text[p];
    }
  }
  return out;
}

/// Reads the numeric value of a top-level `"key": number` pair (same scope as jsonStringField).
/// nullopt if absent or null.
inline std::optional<double> jsonNumberField(const std::string& text, const std::string& key) {
  const std::string pattern = "\"" + jsonEscape(key) + "\":";
  size_t p = text.find(pattern);
  if (p == std::string::npos) return std::nullopt;
  p += pattern.size();
  while (p < text.size() && (text[p] == ' ' || text[p] == '\n' || text[p] == '\t')) ++p;
  const char* begin = text.c_str() + p;
  char* end = nullptr;
  const double v = std::strtod(begin, &end);
  if (end == begin) return std::nullopt;
  return v;
}

}  // namespace geogs::system
