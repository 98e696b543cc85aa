// Small helpers for the line-based text formats of the datasets (TUM lists and trajectories,
// 7-Scenes matrices, Replica traj.txt). Errors name "file:line", the offending text and the rule.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace geogs {

/// Splits a data line as the TUM tools do: ',' and '\t' count as spaces, runs of spaces are one
/// separator. Returns false for a blank line or a comment (first non-space character '#').
bool splitDataLine(const std::string& line, std::vector<std::string>* fields);

/// One data line of a text file, as forEachDataLine hands it over.
struct DataLine {
  const std::vector<std::string>& fields;  ///< the line split by splitDataLine
  const std::string& where;                ///< "file:line", for error messages
  const std::string& text;                 ///< the line as read, for error messages
};

/// Opens `path` (InputError "cannot open <what> (missing or unreadable)" when it cannot) and calls `fn`
/// for each of its data lines in order; blank lines and comments are skipped (see splitDataLine).
void forEachDataLine(const std::string& path, const std::string& what, const std::function<void(const DataLine&)>& fn);

/// Parses a whole field as a finite double; throws InputError "<where>: field '<text>' ..." quoting `line`.
double parseFiniteDouble(const std::string& field, const std::string& where, const std::string& line);

/// `v` as the shortest text (6 to 17 significant digits, C locale) that reads back to the same double: what the
/// effective config files write, so that a run fed them reads the values it ran with.
std::string exactDoubleText(double v);

/// Reads all numbers of a whitespace-separated numeric text file (e.g. a 4x4 pose matrix) and checks
/// their count; comment lines are skipped. Throws naming file:line on a bad number.
std::vector<double> readNumbers(const std::string& path, size_t expected_count);

/// Directory/file helpers with InputError on failure.
bool fileExists(const std::string& path);
bool directoryExists(const std::string& path);
void requireDirectory(const std::string& path, const std::string& what);
void requireFile(const std::string& path, const std::string& what);
/// Creates a directory and its parents (no error if it exists).
void makeDirectories(const std::string& path);
/// "a" + "/" + "b" unless b is absolute.
std::string joinPath(const std::string& a, const std::string& b);

}  // namespace geogs
