#include "core/text_parse.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <locale>
#include <sstream>

#include "core/error.h"

namespace geogs {

bool splitDataLine(const std::string& line, std::vector<std::string>* fields) {
  fields->clear();
  std::string cur;
  bool first_char = true;
  for (char ch : line) {
    if (ch == ',' || ch == '\t' || ch == ' ' || ch == '\r' || ch == '\n') {
      if (!cur.empty()) fields->push_back(cur);
      cur.clear();
      continue;
    }
    if (first_char && ch == '#' && fields->empty() && cur.empty()) return false;
    first_char = false;
    cur.push_back(ch);
  }
  if (!cur.empty()) fields->push_back(cur);
  return !fields->empty();
}

double parseFiniteDouble(const std::string& field, const std::string& where, const std::string& line) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(field.c_str(), &end);
  if (end == field.c_str() || *end != '\0')
    throwInputError(where, "field '" + field + "' is not a number: '" + line + "'");
  if (errno == ERANGE || !std::isfinite(v))
    throwInputError(where, "field '" + field + "' is not finite (NaN/Inf/out of range): '" + line + "'");
  return v;
}

void forEachDataLine(const std::string& path, const std::string& what, const std::function<void(const DataLine&)>& fn) {
  std::ifstream in(path);
  if (!in) throwInputError(path, "cannot open " + what + " (missing or unreadable)");
  std::string line;
  std::vector<std::string> fields;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (!splitDataLine(line, &fields)) continue;
    const std::string where = path + ":" + std::to_string(line_no);
    fn(DataLine{fields, where, line});
  }
  if (in.bad()) throwInputError(path, "I/O error while reading");
}

std::vector<double> readNumbers(const std::string& path, size_t expected_count) {
  std::vector<double> values;
  forEachDataLine(path, "file", [&](const DataLine& l) {
    for (const std::string& f : l.fields) values.push_back(parseFiniteDouble(f, l.where, l.text));
  });
  if (values.size() != expected_count)
    throwInputError(path, "number count", values.size(), "must be " + std::to_string(expected_count));
  return values;
}

bool fileExists(const std::string& path) {
  std::error_code ec;
  return std::filesystem::is_regular_file(path, ec);
}

bool directoryExists(const std::string& path) {
  std::error_code ec;
  return std::filesystem::is_directory(path, ec);
}

void requireDirectory(const std::string& path, const std::string& what) {
  if (!directoryExists(path)) throwInputError(path, what + ": directory does not exist");
}

void requireFile(const std::string& path, const std::string& what) {
  if (!fileExists(path)) throwInputError(path, what + ": file does not exist");
}

void makeDirectories(const std::string& path) {
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  if (ec || !directoryExists(path)) throwInputError(path, "cannot create directory: " + ec.message());
}

std::string joinPath(const std::string& a, const std::string& b) {
  if (b.empty()) return a;
  if (a.empty() || b.front() == '/') return b;
  if (a.back() == '/') return a + b;
  return a + "/" + b;
}

std::string exactDoubleText(double v) {
  for (int precision = 6; precision < 17; ++precision) {
    std::ostringstream os;
    os.imbue(std::locale::classic());
    os << std::setprecision(precision) << v;
    // strtod, not stod: stod throws on a subnormal (5e-324) instead of reading it
    if (std::strtod(os.str().c_str(), nullptr) == v) return os.str();
  }
  std::ostringstream os;
  os.imbue(std::locale::classic());
  os << std::setprecision(17) << v;
  return os.str();
}

}  // namespace geogs
