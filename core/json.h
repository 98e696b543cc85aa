// JSON for every file and stdout line the project writes or reads (summary.json, cameras.json,
// mapper_stats.json, the benchmarks' and evaluation tools' last line): nlohmann::json, Debian's
// nlohmann-json3-dev. Keys keep their insertion order, so a file reads in the order it was built.
//
// Numbers are written as the shortest text that reads back to the same double (a float as the shortest text
// of the float); NaN and infinities become null (JSON has neither). Strings that are not valid UTF-8 (a path
// on a Latin-1 file system) are written with U+FFFD in place of the bad bytes instead of failing the file.
#pragma once

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <type_traits>
#include <vector>

namespace geogs {

using Json = nlohmann::ordered_json;

/// One line, no spaces: `{"a":1,"b":[2,3]}`.
std::string jsonLine(const Json& j);
/// Two-space indentation, one member per line, no trailing newline.
std::string jsonPretty(const Json& j);
/// A float as the double that its shortest decimal text denotes (0.1f -> 0.1, not 0.10000000149011612).
double jsonFloat(float f);
/// `v` rounded to `decimals` places, so that a benchmark line shows 12.346 rather than every digit of a timing.
double jsonRounded(double v, int decimals);

/// The top-level member `key` of the JSON object in `text` as a string / a number; nullopt when the text is
/// not a JSON object, the member is absent, or it has another type (null included).
std::optional<std::string> jsonStringField(const std::string& text, const std::string& key);
std::optional<double> jsonNumberField(const std::string& text, const std::string& key);

/// Builds one JSON value in the order it is written: beginObject() / key() / value() / endObject(), arrays
/// alike; field(k, v) = key(k).value(v). str() is jsonPretty or jsonLine of the value built.
class JsonWriter {
 public:
  explicit JsonWriter(bool pretty = false) : pretty_(pretty) {}

  JsonWriter& beginObject() { return open(Json::object()); }
  JsonWriter& endObject() { return close(); }
  JsonWriter& beginArray() { return open(Json::array()); }
  JsonWriter& endArray() { return close(); }
  JsonWriter& key(const std::string& k);
  JsonWriter& value(Json v);
  /// Numbers and booleans keep their type (an int is written as 3, a double as 3.0).
  template <typename T, std::enable_if_t<std::is_arithmetic_v<T>, int> = 0>
  JsonWriter& value(T v) {
    if constexpr (std::is_same_v<T, float>) return value(Json(jsonFloat(v)));
    else return value(Json(v));
  }
  JsonWriter& value(const std::string& s) { return value(Json(s)); }
  JsonWriter& value(const char* s) { return value(Json(std::string(s))); }
  JsonWriter& null() { return value(Json(nullptr)); }
  template <typename V>
  JsonWriter& field(const std::string& k, const V& v) {
    key(k);
    return value(v);
  }
  template <typename V>
  JsonWriter& array(const std::string& k, const std::vector<V>& values) {
    key(k);
    beginArray();
    for (const V& v : values) value(v);
    return endArray();
  }

  /// The value built (every container ended; a logic_error otherwise).
  std::string str() const;

 private:
  JsonWriter& open(Json container);
  JsonWriter& close();
  void insert(Json v);
  bool pretty_;
  Json root_;
  bool has_root_ = false;
  std::vector<Json> open_;             ///< containers begun and not yet ended, innermost last
  std::vector<std::string> open_keys_;  ///< the key each open container goes under in its parent ("" in arrays)
  std::optional<std::string> key_;     ///< the key the next value goes under
};

}  // namespace geogs
