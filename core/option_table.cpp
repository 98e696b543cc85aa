#include "core/option_table.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <sstream>

#include "core/error.h"
#include "core/text_parse.h"

namespace geogs {
namespace {

std::string at(const std::string& where, const YAML::Node& node) {
  const YAML::Mark m = node.Mark();
  if (m.line < 0) return where;
  return where + ":" + std::to_string(m.line + 1);
}

std::string scalarText(const YAML::Node& node) {
  if (node.IsScalar()) return node.Scalar();
  std::ostringstream os;
  os << node;
  return os.str();
}

std::string article(const std::string& type) {
  return (!type.empty() && std::string("aeiou").find(type[0]) != std::string::npos) ? "an " : "a ";
}

/// yaml-cpp's conversion of a scalar's text: what `node.as<T>()` gives for a file's scalar, for every source.
template <typename T>
bool yamlConvert(const std::string& text, T* out) {
  try {
    *out = YAML::Node(text).as<T>();
    return true;
  } catch (const YAML::Exception&) {
    return false;
  }
}

/// A decimal integer's magnitude and sign. Parsed from the text, not with yaml-cpp's as<int>(), which reads a
/// leading 0 as octal ("010" -> 8) and rejects "08000": a config value is decimal whatever its zeros.
bool decimalMagnitude(const std::string& t, unsigned long long* magnitude, bool* negative, bool* overflow) {
  *negative = !t.empty() && t[0] == '-';
  const size_t first = (!t.empty() && (t[0] == '+' || t[0] == '-')) ? 1 : 0;
  bool digits = first < t.size();
  for (size_t j = first; j < t.size(); ++j) digits = digits && std::isdigit(static_cast<unsigned char>(t[j]));
  if (!digits) return false;
  errno = 0;
  *magnitude = std::strtoull(t.c_str() + first, nullptr, 10);
  *overflow = errno == ERANGE;
  return true;
}

/// The integer in `text` within [lo, hi] (the field's type); `integral_real` also takes a finite number with no
/// fractional part ("640.0").
long long readInteger(const std::string& text, const std::string& where, const std::string& name, long long lo,
                      unsigned long long hi, const char* type_name, bool integral_real) {
  unsigned long long m = 0;
  bool neg = false, overflow = false;
  if (decimalMagnitude(text, &m, &neg, &overflow)) {
    const unsigned long long neg_limit = static_cast<unsigned long long>(-(lo + 1)) + 1;  // |lo|
    if (overflow || (neg ? (m > neg_limit) : (m > hi)))
      throwInputError(where, name, text, std::string("must be ") + type_name + " (out of range)");
    if (neg && m == 0) return 0;
    return neg ? -static_cast<long long>(m - 1) - 1 : static_cast<long long>(m);
  }
  double v = 0;
  if (integral_real && yamlConvert(text, &v) && std::isfinite(v) && v == std::floor(v)) {
    if (v < static_cast<double>(lo) || v > static_cast<double>(hi) || v >= 9223372036854775808.0)
      throwInputError(where, name, text, std::string("must be ") + type_name + " (out of range)");
    return static_cast<long long>(v);
  }
  throwInputError(where, name, text, std::string("must be ") + type_name);
}

size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      const bool same =
          std::tolower(static_cast<unsigned char>(a[i - 1])) == std::tolower(static_cast<unsigned char>(b[j - 1]));
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (same ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

/// " (did you mean K?)" for the field name closest to `name`, within 3 edits (further is no misspelling).
std::string suggestion(const OptionTable& table, const std::string& name) {
  std::string best;
  size_t best_d = 4;
  for (const OptionTable::Field& f : table.fields()) {
    std::vector<std::string> names = f.aliases;
    names.insert(names.begin(), f.key);
    for (const std::string& n : names)
      if (const size_t d = editDistance(name, n); d < best_d) {
        best_d = d;
        best = n;
      }
  }
  return best.empty() ? std::string() : " (did you mean " + best + "?)";
}

bool matchesPattern(std::string_view pattern, const std::string& key) {
  if (!pattern.empty() && pattern.back() == '.') return key.compare(0, pattern.size(), pattern) == 0;
  return key == pattern;
}

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

/// The flat file's keys checked on its text, before YAML sees it (yaml-cpp keeps one of two equal keys without a
/// word, and readers disagree on "0320"). Top-level lines only: an opencv-matrix's rows/cols/data are indented.
void checkFlatKeys(const OptionTable& table, const std::string& text, const std::string& where,
                   const FlatFileRules& rules) {
  std::map<std::string, int> seen;  // key -> line
  int line_no = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    const size_t eol = text.find('\n', pos);
    const std::string line = text.substr(pos, eol == std::string::npos ? std::string::npos : eol - pos);
    pos = eol == std::string::npos ? text.size() + 1 : eol + 1;
    ++line_no;
    if (line.empty() || line[0] == ' ' || line[0] == '\t' || line[0] == '#' || line[0] == '%' || line[0] == '-')
      continue;
    const std::string here = where + ":" + std::to_string(line_no);
    // YAML's explicit key ("? [a, b]" with ": value" on the next line) would pass the checks below unseen
    // (no colon on its line, an empty key on the next) and reach the reader as a non-scalar key.
    if (line[0] == '?')
      throwInputError(here, "key", trim(line), "must be a plain 'Key: value' line (YAML '?' keys are not keys here)");
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;  // not a key line; the YAML reader reports what it is
    const std::string key = trim(line.substr(0, colon));
    std::string value = trim(line.substr(colon + 1));
    if (const size_t hash = value.find(" #"); hash != std::string::npos) value = trim(value.substr(0, hash));
    if (key.empty()) continue;
    if (auto it = seen.find(key); it != seen.end())
      throwInputError(here, key, value, "appears twice (also on line " + std::to_string(it->second) + "): keep one");
    seen[key] = line_no;
    for (std::string_view u : rules.unsupported)
      if (matchesPattern(u, key))
        throwInputError(here, key, value,
                        "changes ORB-SLAM3's behaviour and is not supported here (remove it, or use a camera file "
                        "without it)");
    bool ignored = false;
    for (std::string_view i : rules.ignored) ignored = ignored || matchesPattern(i, key);
    if (!table.find(key) && !ignored) throwInputError(here, key, value, "is not a known key" + suggestion(table, key));
    // Decimal integers only: "0320" is 320 to one reader and octal 208 to another (ORB-SLAM3's OpenCV reader).
    std::string digits = value;
    if (!digits.empty() && (digits[0] == '+' || digits[0] == '-')) digits = digits.substr(1);
    if (digits.size() > 1 && digits[0] == '0' &&
        std::all_of(digits.begin(), digits.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
      throwInputError(here, key, value, "must be written in decimal without a leading 0 (some readers take it as octal)");
  }
}

/// Sets `f` from a file's value node (a scalar, else an error naming the type).
void setFromNode(const OptionTable::Field& f, const YAML::Node& value, const std::string& where,
                 const std::string& name) {
  if (!value.IsScalar()) throwInputError(at(where, value), name, scalarText(value), "must be " + article(f.type) + f.type);
  f.set(value.Scalar(), at(where, value), name);
}

YAML::Node loadYaml(const std::string& text, const std::string& where) {
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throwInputError(where + ":" + std::to_string(e.mark.line + 1), "invalid YAML: " + e.msg);
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
OptionTable::Field& OptionTable::addCustom(std::string key, std::string type, Setter set,
                                           std::function<std::string()> get, std::string doc) {
  Field f;
  f.key = std::move(key);
  f.type = std::move(type);
  f.doc = std::move(doc);
  f.set = std::move(set);
  f.get = std::move(get);
  fields_.push_back(std::move(f));
  return fields_.back();
}

namespace {
/// A signed integer field of type T: decimal within T's range (`integral_real`: also "640.0").
template <typename T>
OptionTable::Field& addSigned(OptionTable& table, std::string key, T& field, std::string doc, const char* type_name) {
  OptionTable::Field& f =
      table.addCustom(std::move(key), "integer", nullptr, [&field] { return std::to_string(field); }, std::move(doc));
  f.set = [&field, &f, type_name](const std::string& text, const std::string& where, const std::string& name) {
    field = static_cast<T>(readInteger(text, where, name, std::numeric_limits<T>::min(), std::numeric_limits<T>::max(),
                                       type_name, f.integral_real));
  };
  return f;
}
}  // namespace

OptionTable::Field& OptionTable::addInt(std::string key, int& field, std::string doc) {
  return addSigned(*this, std::move(key), field, std::move(doc), "a 32-bit integer");
}

OptionTable::Field& OptionTable::addInt64(std::string key, int64_t& field, std::string doc) {
  return addSigned(*this, std::move(key), field, std::move(doc), "a 64-bit integer");
}

OptionTable::Field& OptionTable::addUint64(std::string key, uint64_t& field, std::string doc) {
  return addCustom(std::move(key), "non-negative integer",
                   [&field](const std::string& text, const std::string& where, const std::string& name) {
                     unsigned long long m = 0;
                     bool neg = false, overflow = false;
                     if (!decimalMagnitude(text, &m, &neg, &overflow) || (neg && m != 0))
                       throwInputError(where, name, text, "must be a non-negative integer");
                     if (overflow) throwInputError(where, name, text, "must be a non-negative integer (out of range)");
                     field = static_cast<uint64_t>(m);
                   },
                   [&field] { return std::to_string(field); }, std::move(doc));
}

double parseOptionNumber(const std::string& text, const std::string& at, const std::string& name) {
  double v = 0;
  if (!yamlConvert(text, &v)) throwInputError(at, name, text, "must be a number");
  if (!std::isfinite(v)) throwInputError(at, name, text, "must be a finite number");
  return v;
}

long long parseOptionInteger(const std::string& text, const std::string& at, const std::string& name, long long lo,
                             long long hi, bool integral_real) {
  const long long v = readInteger(text, at, name, std::numeric_limits<long long>::min(),
                                  std::numeric_limits<long long>::max(), "an integer", integral_real);
  if (v < lo || v > hi)
    throwInputError(at, name, text, "must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

OptionTable::Field& OptionTable::addDouble(std::string key, double& field, std::string doc) {
  return addCustom(std::move(key), "number",
                   [&field](const std::string& text, const std::string& where, const std::string& name) {
                     field = parseOptionNumber(text, where, name);
                   },
                   [&field] { return exactDoubleText(field); }, std::move(doc));
}

OptionTable::Field& OptionTable::addBool(std::string key, bool& field, std::string doc) {
  return addCustom(std::move(key), "boolean (true/false)",
                   [&field](const std::string& text, const std::string& where, const std::string& name) {
                     bool v = false;
                     if (!yamlConvert(text, &v)) throwInputError(where, name, text, "must be a boolean (true/false)");
                     field = v;
                   },
                   [&field] { return std::string(field ? "true" : "false"); }, std::move(doc));
}

OptionTable::Field& OptionTable::addString(
    std::string key, std::string& field, std::string doc,
    std::function<void(const std::string&, const std::string&, const std::string&)> check) {
  Field& f = addCustom(std::move(key), "string",
                       [&field, check](const std::string& text, const std::string& where, const std::string& name) {
                         if (check) check(text, where, name);
                         field = text;
                       },
                       [&field] { return field; }, std::move(doc));
  f.quoted = true;
  return f;
}

const OptionTable::Field* OptionTable::find(const std::string& name) const {
  for (const Field& f : fields_) {
    if (f.key == name) return &f;
    for (const std::string& a : f.aliases)
      if (a == name) return &f;
  }
  return nullptr;
}

std::vector<std::string> OptionTable::sections() const {
  std::set<std::string> s;
  for (const Field& f : fields_) s.insert(f.key.substr(0, f.key.find('.')));
  return {s.begin(), s.end()};
}

std::set<std::string> OptionTable::assign(const std::vector<std::string>& assignments, const std::string& where) const {
  std::set<std::string> set_keys;
  for (const std::string& a : assignments) {
    const size_t eq = a.find('=');
    if (eq == std::string::npos || eq == 0)
      throwInputError(where, "--set", a, "must be name=value (e.g. training.seed=3, Camera.fps=30)");
    const std::string name = a.substr(0, eq), value = a.substr(eq + 1);
    const Field* f = find(name);
    if (!f) throwInputError(where, name, value, "is not a known key" + suggestion(*this, name));
    // The value is read as the file's YAML scalar would be: the same types, the same rules.
    YAML::Node node;
    try {
      node = YAML::Load(value);
    } catch (const YAML::Exception& e) {
      throwInputError(where, name, value, std::string("is not a YAML scalar (") + e.msg + ")");
    }
    if (value.empty() || !node.IsScalar()) throwInputError(where, name, value, "must be one scalar value");
    f->set(node.Scalar(), where, name);
    set_keys.insert(f->key);
  }
  return set_keys;
}

// ---------------------------------------------------------------------------------------------------------------
std::string normalizeOpenCvYaml(const std::string& text) {
  std::string out;
  out.reserve(text.size() + 64);
  size_t pos = 0;
  bool first = true;
  while (pos < text.size()) {
    size_t eol = text.find('\n', pos);
    const bool last = eol == std::string::npos;
    std::string line = text.substr(pos, last ? std::string::npos : eol - pos);
    pos = last ? text.size() : eol + 1;
    if (first && line.rfind("%YAML", 0) == 0) line.clear();  // keeps the line count
    first = false;
    // "Key:value" -> "Key: value": a key made of [A-Za-z0-9_.] from column 0, then ':' and a non-blank.
    size_t k = 0;
    while (k < line.size() && (std::isalnum(static_cast<unsigned char>(line[k])) || line[k] == '_' || line[k] == '.'))
      ++k;
    if (k > 0 && k + 1 < line.size() && line[k] == ':' && line[k + 1] != ' ' && line[k + 1] != '\t' &&
        line[k + 1] != '\r' && line[k + 1] != ':')
      line.insert(k + 1, " ");
    out += line;
    if (!last) out += '\n';
  }
  return out;
}

std::set<std::string> readFlatYaml(const OptionTable& table, const std::string& text, const std::string& where,
                                   const FlatFileRules& rules) {
  checkFlatKeys(table, text, where, rules);
  // OpenCV FileStorage writes "%YAML:1.0" (not YAML 1.2) and reads "key:value" without the space: both are
  // normalised with the line count kept, so that reported line numbers match the file.
  const YAML::Node root = loadYaml(normalizeOpenCvYaml(text), where);
  if (!root.IsMap()) throwInputError(where, "must be a YAML map of 'key: value' lines");
  std::set<std::string> present;
  try {
    for (const OptionTable::Field& f : table.fields()) {
      std::vector<std::string> names = f.aliases;
      names.insert(names.begin(), f.key);
      for (const std::string& n : names) {
        // Keys compared as scalars: a YAML complex key is no key of a flat file.
        auto it = std::find_if(root.begin(), root.end(),
                               [&](const auto& kv) { return kv.first.IsScalar() && kv.first.Scalar() == n; });
        if (it == root.end()) continue;
        setFromNode(f, it->second, where, n);
        present.insert(f.key);
        break;  // the first present of the key and its aliases (ORB-SLAM3's name before ORB-SLAM2's)
      }
    }
  } catch (const YAML::Exception& e) {  // anything the checks above did not foresee still names the file
    throwInputError(where + ":" + std::to_string(e.mark.line + 1), std::string("YAML error: ") + e.msg);
  }
  for (const std::vector<std::string>& alternatives : rules.required) {
    if (std::any_of(alternatives.begin(), alternatives.end(), [&](const std::string& k) { return present.count(k); }))
      continue;
    std::string message = "missing required key '" + alternatives.front() + "'";
    for (size_t i = 1; i < alternatives.size(); ++i) message += (i == 1 ? " (or '" : ", or '") + alternatives[i] + "'";
    throwInputError(where, message + (alternatives.size() > 1 ? ")" : ""));
  }
  return present;
}

void readNestedYaml(const OptionTable& table, const std::string& text, const std::string& where,
                    bool require_all_sections) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throwInputError(where + ":" + std::to_string(e.mark.line + 1), std::string("YAML syntax error: ") + e.msg);
  }
  const std::vector<std::string> sections = table.sections();
  auto known = [&] {
    std::string k;
    for (const std::string& s : sections) k += (k.empty() ? "" : ", ") + s;
    return k;
  };
  if (root.IsNull()) {
    if (require_all_sections)
      throwInputError(where, "the file is empty (the file names every section: " + known() + ")");
    return;
  }
  try {
    if (!root.IsMap()) throwInputError(at(where, root), "top level must be a map of sections");
    std::set<std::string> seen_sections;
    for (const auto& sec : root) {
      if (!sec.first.IsScalar()) throwInputError(at(where, sec.first), "section", scalarText(sec.first), "must be a name");
      const std::string name = sec.first.Scalar();
      // yaml-cpp keeps the last of two equal keys without a word: a second section would silently win.
      if (!seen_sections.insert(name).second)
        throwInputError(at(where, sec.first), "section", name, "appears twice (merge the two blocks)");
      if (!std::binary_search(sections.begin(), sections.end(), name))
        throwInputError(at(where, sec.first), "section", name, "is unknown (known: " + known() + ")");
      if (sec.second.IsNull()) continue;
      if (!sec.second.IsMap()) throwInputError(at(where, sec.second), name, scalarText(sec.second), "must be a map");
      std::set<std::string> seen_keys;
      for (const auto& kv : sec.second) {
        if (!kv.first.IsScalar()) throwInputError(at(where, kv.first), name, scalarText(kv.first), "keys must be names");
        const std::string key = name + "." + kv.first.Scalar();
        if (!seen_keys.insert(key).second)
          throwInputError(at(where, kv.first), key, scalarText(kv.second), "is given twice");
        const OptionTable::Field* f = table.find(key);
        if (!f) throwInputError(at(where, kv.first), key, scalarText(kv.second), "unknown key" + suggestion(table, key));
        setFromNode(*f, kv.second, where, key);
      }
    }
    if (require_all_sections) {
      std::string missing;
      for (const std::string& s : sections)
        if (!seen_sections.count(s)) missing += (missing.empty() ? "" : ", ") + s;
      if (!missing.empty())
        throwInputError(where, "sections", "missing: " + missing,
                        "the file must name every section (`name: {}` keeps its defaults)");
    }
  } catch (const YAML::Exception& e) {  // anything the checks above did not foresee still names the file
    throwInputError(where + ":" + std::to_string(e.mark.line + 1), std::string("YAML error: ") + e.msg);
  }
}

namespace {
std::string valueText(const OptionTable::Field& f) {
  const std::string v = f.get();
  return f.quoted ? "\"" + v + "\"" : v;
}
}  // namespace

std::string writeFlatYaml(const OptionTable& table) {
  std::string out;
  for (const OptionTable::Field& f : table.fields())
    if (f.written) out += f.key + ": " + valueText(f) + "\n";
  return out;
}

std::string writeNestedYaml(const OptionTable& table) {
  std::map<std::string, std::map<std::string, std::string>> sections;
  for (const OptionTable::Field& f : table.fields()) {
    if (!f.written) continue;
    const size_t dot = f.key.find('.');
    sections[f.key.substr(0, dot)][f.key.substr(dot + 1)] = valueText(f);
  }
  std::string out;
  for (const auto& [name, keys] : sections) {
    out += name + ":\n";
    for (const auto& [key, value] : keys) out += "  " + key + ": " + value + "\n";
  }
  return out;
}

std::string describeOptions(const OptionTable& table) {
  size_t width = 0;
  for (const OptionTable::Field& f : table.fields()) width = std::max(width, f.key.size() + f.get().size() + 3);
  std::string out;
  for (const OptionTable::Field& f : table.fields()) {
    std::string line = "  " + f.key + " = " + valueText(f);
    line.resize(std::max(line.size() + 2, width + 6), ' ');
    line += "(" + f.type + ")";
    if (!f.doc.empty()) line += " " + f.doc;
    for (const std::string& a : f.aliases) line += (a == f.aliases.front() ? " [also: " : ", ") + a;
    if (!f.aliases.empty()) line += "]";
    out += line + "\n";
  }
  return out;
}

}  // namespace geogs
