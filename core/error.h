// Error reporting for bad input. Every message names where the problem is (file, line or field),
// the offending value and the rule it breaks, so that a user can fix their data or config.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace geogs {

/// Thrown for any invalid input: missing/corrupt files, malformed lines, bad config values.
class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& what) : std::runtime_error(what) {}
};

/// Builds "<where>: <field> = <value>: <rule>" and throws InputError.
/// `where` is a file path, "file:line", or a config section.
template <typename V>
[[noreturn]] void throwInputError(const std::string& where, const std::string& field, const V& value,
                                  const std::string& rule) {
  std::ostringstream os;
  os << where << ": " << field << " = " << value << ": " << rule;
  throw InputError(os.str());
}

/// Throws InputError with "<where>: <message>".
[[noreturn]] inline void throwInputError(const std::string& where, const std::string& message) {
  throw InputError(where + ": " + message);
}

/// Option checks in the COLMAP/Ceres style: CHECK_OPTION(opts, field, cond, "rule").
/// Throws InputError "<Struct>.<field> = <value>: must satisfy <rule>".
#define GEOGS_CHECK_OPTION(struct_name, obj, field, cond, rule)                                  \
  do {                                                                                          \
    if (!(cond)) ::geogs::throwInputError(struct_name, #field, (obj).field, "must be " rule);   \
  } while (0)

}  // namespace geogs
