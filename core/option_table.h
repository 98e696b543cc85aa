// One table-driven binding of an options struct to its text forms: the YAML files (both dialects this project
// reads) and the command line's `--set name=value`. A table is built by a `bind*` function over a struct's
// fields (a key, its aliases, a type, a line of doc each); from it come
//   * the readers: the mapper's nested YAML (`section:` then `  key: value`) and ORB-SLAM3's flat camera files
//     (`Camera1.fx: 517.3`, with ORB-SLAM2's older names as aliases, OpenCV's %YAML:1.0 dialect);
//   * `--set name=value` assignments, read with the same rules as the file's scalar;
//   * the writers (every field, defaults filled in, numbers as the shortest text that reads back exactly: a
//     written file read back gives the same struct) and the help listing.
// Every scalar is converted by one rule per type, whichever the source:
//   integer   decimal digits with an optional sign, within the field's type (a leading 0 is not octal: "010"
//             is 10; fields marked acceptIntegralReal() also take "640.0", as ORB-SLAM3's OpenCV reader does);
//   number    a finite decimal number (".inf", "nan" are refused);
//   boolean   YAML's true/false (and yes/no, on/off);
//   string    the scalar's text; enumerations name one of their values.
// Ranges and cross-field rules are the struct's Check(), called once by the struct's loader after all sources.
// Errors are InputError "<file>:<line>: <key> = <value>: <rule>".
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/error.h"

namespace geogs {

class OptionTable {
 public:
  // The setters point into the bound struct and into the table's own fields: a table stays where it was built.
  OptionTable() = default;
  OptionTable(const OptionTable&) = delete;
  OptionTable& operator=(const OptionTable&) = delete;

  /// Sets a field from a scalar's text; `at` ("<file>:<line>" or "command line") and `name` (the key as the
  /// source wrote it) go into error messages.
  using Setter = std::function<void(const std::string& text, const std::string& at, const std::string& name)>;

  struct Field {
    std::string key;                   ///< "section.key" (nested files) or the flat file's key ("Camera1.fx")
    std::vector<std::string> aliases;  ///< other names of the field, read when `key` is absent (flat files)
    std::string type;                  ///< "integer", "number", "boolean", "string", "one of a | b"
    std::string doc;                   ///< one line for the help listing and written files' comments
    Setter set;
    std::function<std::string()> get;  ///< the value as text that `set` reads back to the same value
    bool quoted = false;               ///< written in double quotes (strings)
    bool written = true;               ///< written by the writers (false: an input-only form, e.g. Camera.bf)
    bool integral_real = false;        ///< integer field that also reads "640.0" (flat camera files)

    Field& alias(std::string name) {
      aliases.push_back(std::move(name));
      return *this;
    }
    Field& inputOnly() {
      written = false;
      return *this;
    }
    Field& acceptIntegralReal() {
      integral_real = true;
      return *this;
    }
  };

  Field& addInt(std::string key, int& field, std::string doc = "");
  Field& addInt64(std::string key, int64_t& field, std::string doc = "");
  Field& addUint64(std::string key, uint64_t& field, std::string doc = "");
  Field& addDouble(std::string key, double& field, std::string doc = "");
  Field& addBool(std::string key, bool& field, std::string doc = "");
  /// A string field; `check(value, at, name)` may throw for a value it refuses.
  Field& addString(std::string key, std::string& field, std::string doc = "",
                   std::function<void(const std::string&, const std::string&, const std::string&)> check = {});
  /// A field stored as one of `names`' values, written as its name.
  template <typename E>
  Field& addEnum(std::string key, E& field, std::vector<std::pair<std::string, E>> names, std::string doc = "");
  /// A field with its own conversion (`type` names what it takes).
  Field& addCustom(std::string key, std::string type, Setter set, std::function<std::string()> get,
                   std::string doc = "");

  /// Fields in the order they were added (the flat writer's order).
  const std::deque<Field>& fields() const { return fields_; }
  /// The field named `name` (its key or an alias), or nullptr.
  const Field* find(const std::string& name) const;
  /// Section names of a nested table ("section" of "section.key"), sorted.
  std::vector<std::string> sections() const;

  /// Applies `name=value` assignments in order (a later one wins): the value is read as the file's YAML scalar
  /// would be. `where` names the source ("command line"). Returns the keys set.
  std::set<std::string> assign(const std::vector<std::string>& assignments, const std::string& where) const;

 private:
  std::deque<Field> fields_;  // a deque: Field& handed out by add* stays valid
};

/// How a flat (ORB-SLAM3-style) file names keys that are not fields of its table.
struct FlatFileRules {
  /// Keys or, ending in '.', namespaces that configure what this project does not have and change nothing it
  /// computes: accepted and ignored (Viewer.*).
  std::vector<std::string_view> ignored;
  /// Keys or namespaces that would change results and are not implemented here: errors.
  std::vector<std::string_view> unsupported;
  /// Keys that must be present: each entry one key, or alternatives of which one must be (ORB-SLAM3's Stereo.b or
  /// ORB-SLAM2's Camera.bf), the preferred first.
  std::vector<std::vector<std::string>> required;
};

/// Reads a flat file into `table`'s fields: every top-level key a field's key or alias (else an error naming
/// the closest one), none given twice, integers decimal, then each field from the first present of its key and
/// aliases. Returns the canonical keys that were present. OpenCV's dialect (a "%YAML:1.0" first line, "key:value"
/// without a space) is read as yaml-cpp reads YAML, line numbers kept.
std::set<std::string> readFlatYaml(const OptionTable& table, const std::string& text, const std::string& where,
                                   const FlatFileRules& rules);
/// Reads a nested file (`section:` maps of `key: value`) into `table`: sections and keys known, none given twice;
/// `require_all_sections`: each section must be named (`name: {}` keeps its defaults) and the file non-empty.
void readNestedYaml(const OptionTable& table, const std::string& text, const std::string& where,
                    bool require_all_sections);

/// The fields as a flat file, in table order (`key: value` lines).
std::string writeFlatYaml(const OptionTable& table);
/// The fields as a nested file, sections and keys sorted by name.
std::string writeNestedYaml(const OptionTable& table);
/// One line per field: "  key = value  (type) doc", in table order; for --help listings.
std::string describeOptions(const OptionTable& table);

/// One scalar's text read by the rules above, for fields with their own conversion (addCustom).
double parseOptionNumber(const std::string& text, const std::string& at, const std::string& name);
long long parseOptionInteger(const std::string& text, const std::string& at, const std::string& name, long long lo,
                             long long hi, bool integral_real = false);

/// OpenCV FileStorage YAML text as yaml-cpp reads it, line numbers unchanged: a leading "%YAML..." directive
/// becomes an empty line, and a line "Key:value" (Key = letters, digits, '_', '.', at the start of the line;
/// no space after the colon) becomes "Key: value".
std::string normalizeOpenCvYaml(const std::string& text);

// ---------------------------------------------------------------------------------------------------------------
template <typename E>
OptionTable::Field& OptionTable::addEnum(std::string key, E& field, std::vector<std::pair<std::string, E>> names,
                                         std::string doc) {
  std::string type = "one of";
  for (size_t i = 0; i < names.size(); ++i) type += (i ? " | " : " ") + names[i].first;
  auto get = [&field, names] {
    for (const auto& [name, value] : names)
      if (field == value) return name;
    return std::string("?");
  };
  auto set = [&field, names](const std::string& text, const std::string& at, const std::string& name) {
    std::string allowed;
    for (const auto& [n, value] : names) {
      if (text == n) {
        field = value;
        return;
      }
      allowed += (allowed.empty() ? "" : " or ") + n;
    }
    throwInputError(at, name, text, "must be " + allowed);
  };
  return addCustom(std::move(key), std::move(type), std::move(set), std::move(get), std::move(doc));
}

}  // namespace geogs
