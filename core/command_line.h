// The command line of the tools and benchmarks: CLI11 (Debian's libcli11-dev), with the project's conventions
// on top: --help prints the generated usage and exits 0; a bad or unknown option, a value that does not convert
// or breaks its rule, a missing argument print CLI11's message (it names the option and the value) and exit 2,
// as every bad input of the project does.
//
//   CLI::App app{"evaluate_trajectory: ATE and RPE of a TUM trajectory"};
//   app.add_option("--max-dt", opt.max_dt, "association threshold (s)")->check(geogs::kFinite);
//   if (const auto rc = geogs::parseCommandLine(app, argc, argv)) return *rc;
#pragma once

#include <CLI/CLI.hpp>

#include <optional>
#include <string>
#include <utility>

namespace geogs {

/// Parses argv into `app`'s options. nullopt: go on; otherwise the exit code (0 after --help, the usage on
/// stdout; 2 on an error, the message on stderr).
std::optional<int> parseCommandLine(CLI::App& app, int argc, const char* const* argv);

/// "WxH" (e.g. 1280x720) as its two whole numbers; InputError naming `flag` and the text otherwise. Ranges are
/// the caller's rule.
std::pair<int, int> parseWxH(const std::string& flag, const std::string& text);

/// A number that is neither NaN nor infinite (CLI11 converts "inf" and "nan" to doubles).
extern const CLI::Validator kFinite;

}  // namespace geogs
