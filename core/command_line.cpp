#include "core/command_line.h"

#include <cmath>
#include <filesystem>
#include <iostream>

#include "core/error.h"

namespace geogs {

const CLI::Validator kFinite(
    [](std::string& text) -> std::string {
      double v = 0;
      if (!CLI::detail::lexical_cast(text, v)) return "'" + text + "' is not a number";
      return std::isfinite(v) ? std::string() : "'" + text + "' must be a finite number";
    },
    "FINITE", "finite");

std::pair<int, int> parseWxH(const std::string& flag, const std::string& text) {
  const size_t x = text.find('x');
  int w = 0, h = 0;
  if (x == std::string::npos || !CLI::detail::lexical_cast(text.substr(0, x), w) ||
      !CLI::detail::lexical_cast(text.substr(x + 1), h))
    throwInputError("command line", flag, text, "must be WxH with whole numbers, e.g. 1280x720");
  return {w, h};
}

std::optional<int> parseCommandLine(CLI::App& app, int argc, const char* const* argv) {
  try {
    app.parse(argc, argv);
    return std::nullopt;
  } catch (const CLI::CallForHelp&) {
    std::cout << app.help();
    return 0;
  } catch (const CLI::ParseError& e) {
    const std::string name = argc > 0 ? std::filesystem::path(argv[0]).filename().string() : app.get_name();
    std::cerr << name << ": " << e.what() << " (" << name << " --help lists the options)\n";
    return 2;
  }
}

}  // namespace geogs
