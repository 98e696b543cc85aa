#include "core/json.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

namespace geogs {
namespace {
std::string dump(const Json& j, int indent) { return j.dump(indent, ' ', false, Json::error_handler_t::replace); }

const Json* member(const std::string& text, const std::string& key, Json* storage) {
  *storage = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!storage->is_object()) return nullptr;
  auto it = storage->find(key);
  return it == storage->end() ? nullptr : &*it;
}
}  // namespace

std::string jsonLine(const Json& j) { return dump(j, -1); }
std::string jsonPretty(const Json& j) { return dump(j, 2); }

double jsonFloat(float f) {
  if (!std::isfinite(f)) return static_cast<double>(f);
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf) - 1, f);
  *r.ptr = '\0';
  return std::strtod(buf, nullptr);
}

double jsonRounded(double v, int decimals) {
  // (Beyond 1e15 a double has no decimals left to round, and the text below would not fit.)
  if (!std::isfinite(v) || std::abs(v) >= 1e15 || decimals < 0 || decimals > 15) return v;
  const double scale = std::pow(10.0, decimals);
  const double r = std::round(v * scale) / scale;
  // The shortest text of r can still carry binary noise (0.1 + 0.2); print at the precision and read back.
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, r);
  const double back = std::strtod(buf, nullptr);
  return back == 0 ? 0.0 : back;  // a tiny negative value rounds to 0, not -0
}

std::optional<std::string> jsonStringField(const std::string& text, const std::string& key) {
  Json j;
  const Json* m = member(text, key, &j);
  if (m == nullptr || !m->is_string()) return std::nullopt;
  return m->get<std::string>();
}

std::optional<double> jsonNumberField(const std::string& text, const std::string& key) {
  Json j;
  const Json* m = member(text, key, &j);
  if (m == nullptr || !m->is_number()) return std::nullopt;
  return m->get<double>();
}

JsonWriter& JsonWriter::key(const std::string& k) {
  if (open_.empty() || !open_.back().is_object())
    throw std::logic_error("JsonWriter::key(\"" + k + "\") outside an object");
  key_ = k;
  return *this;
}

void JsonWriter::insert(Json v) {
  if (open_.empty()) {
    if (has_root_) throw std::logic_error("JsonWriter: a second top-level value");
    root_ = std::move(v);
    has_root_ = true;
    return;
  }
  Json& parent = open_.back();
  if (parent.is_object()) {
    if (!key_) throw std::logic_error("JsonWriter: a value in an object without key()");
    parent[*key_] = std::move(v);
  } else {
    parent.push_back(std::move(v));
  }
  key_.reset();
}

JsonWriter& JsonWriter::value(Json v) {
  insert(std::move(v));
  return *this;
}

JsonWriter& JsonWriter::open(Json container) {
  if (!open_.empty() && open_.back().is_object() && !key_)
    throw std::logic_error("JsonWriter: a container in an object without key()");
  open_keys_.push_back(key_.value_or(""));
  key_.reset();
  open_.push_back(std::move(container));
  return *this;
}

JsonWriter& JsonWriter::close() {
  if (open_.empty()) throw std::logic_error("JsonWriter: end without begin");
  Json done = std::move(open_.back());
  open_.pop_back();
  const std::string k = std::move(open_keys_.back());
  open_keys_.pop_back();
  if (!open_.empty() && open_.back().is_object()) key_ = k;
  insert(std::move(done));
  return *this;
}

std::string JsonWriter::str() const {
  if (!open_.empty()) throw std::logic_error("JsonWriter::str() with a container still open");
  return has_root_ ? (pretty_ ? jsonPretty(root_) : jsonLine(root_)) : std::string();
}

}  // namespace geogs
