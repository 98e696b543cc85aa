// The shared option binding (core/option_table.h): one rule per type whatever the source (flat file, nested
// file, --set), the readers' key checks, and writers whose text reads back to the same values.
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <random>
#include <string>

#include "core/option_table.h"
#include "tests/support/input_error.h"

namespace geogs {
namespace {

using test::inputErrorOf;

enum class Colour { kRed, kGreen };

/// A struct with one field of each kind, bound flat and nested.
struct Probe {
  int i = 3;
  int64_t big = -5;
  uint64_t seed = 42;
  double x = 0.25;
  bool on = false;
  std::string name = "PinHole";
  Colour colour = Colour::kRed;
  int width = 0;
};

void bindFlat(OptionTable& t, Probe& p) {
  t.addInt("Probe.i", p.i, "an int").alias("Old.i");
  t.addInt64("Probe.big", p.big);
  t.addUint64("Probe.seed", p.seed);
  t.addDouble("Probe.x", p.x, "a number").alias("Old.x");
  t.addBool("Probe.on", p.on);
  t.addString("Probe.name", p.name);
  t.addEnum("Probe.colour", p.colour, {{"red", Colour::kRed}, {"green", Colour::kGreen}});
  t.addInt("Probe.width", p.width).acceptIntegralReal();
}

void bindNested(OptionTable& t, Probe& p) {
  t.addInt("b.i", p.i);
  t.addInt64("b.big", p.big);
  t.addUint64("a.seed", p.seed);
  t.addDouble("a.x", p.x);
  t.addBool("b.on", p.on);
  t.addEnum("a.colour", p.colour, {{"red", Colour::kRed}, {"green", Colour::kGreen}});
}

/// `value` set into the field `key` of a flat Probe table (through --set, which reads as the file does).
Probe assigned(const std::string& key, const std::string& value) {
  Probe p;
  OptionTable t;
  bindFlat(t, p);
  t.assign({key + "=" + value}, "cli");
  return p;
}
std::string assignError(const std::string& key, const std::string& value) {
  return inputErrorOf([&] { assigned(key, value); });
}

TEST(OptionTable, IntegersAreDecimalWithinTheirType) {
  EXPECT_EQ(assigned("Probe.i", "010").i, 10);  // not octal 8
  EXPECT_EQ(assigned("Probe.i", "+7").i, 7);
  EXPECT_EQ(assigned("Probe.i", "-2147483648").i, std::numeric_limits<int>::min());
  EXPECT_EQ(assigned("Probe.i", "2147483647").i, std::numeric_limits<int>::max());
  EXPECT_NE(assignError("Probe.i", "2147483648").find("out of range"), std::string::npos);
  EXPECT_NE(assignError("Probe.i", "-2147483649").find("out of range"), std::string::npos);
  EXPECT_NE(assignError("Probe.i", "0x10").find("Probe.i = 0x10: must be a 32-bit integer"), std::string::npos);
  EXPECT_NE(assignError("Probe.i", "1.0").find("must be a 32-bit integer"), std::string::npos);
  EXPECT_EQ(assigned("Probe.big", "-9223372036854775808").big, std::numeric_limits<int64_t>::min());
  EXPECT_NE(assignError("Probe.big", "9223372036854775808").find("out of range"), std::string::npos);
  EXPECT_EQ(assigned("Probe.seed", "18446744073709551615").seed, std::numeric_limits<uint64_t>::max());
  EXPECT_NE(assignError("Probe.seed", "18446744073709551616").find("out of range"), std::string::npos);
  EXPECT_NE(assignError("Probe.seed", "-1").find("non-negative"), std::string::npos);
  EXPECT_EQ(assigned("Probe.seed", "-0").seed, 0u);
  // ORB-SLAM3's reader takes "640.0" for an int: fields that say so do too, never a fraction.
  EXPECT_EQ(assigned("Probe.width", "640.0").width, 640);
  EXPECT_EQ(assigned("Probe.width", "6.4e2").width, 640);
  EXPECT_NE(assignError("Probe.width", "640.5").find("must be a 32-bit integer"), std::string::npos);
  EXPECT_NE(assignError("Probe.width", "3e9").find("out of range"), std::string::npos);
}

TEST(OptionTable, NumbersBooleansStringsAndEnumerations) {
  EXPECT_EQ(assigned("Probe.x", "1e-3").x, 1e-3);
  EXPECT_EQ(assigned("Probe.x", "-2").x, -2.0);
  EXPECT_NE(assignError("Probe.x", ".inf").find("must be a finite number"), std::string::npos);
  EXPECT_NE(assignError("Probe.x", ".nan").find("must be a finite number"), std::string::npos);
  EXPECT_NE(assignError("Probe.x", "abc").find("Probe.x = abc: must be a number"), std::string::npos);
  EXPECT_TRUE(assigned("Probe.on", "true").on);
  EXPECT_TRUE(assigned("Probe.on", "yes").on);
  EXPECT_FALSE(assigned("Probe.on", "off").on);
  EXPECT_NE(assignError("Probe.on", "2").find("must be a boolean"), std::string::npos);
  EXPECT_EQ(assigned("Probe.name", "\"KB8\"").name, "KB8");  // quotes are YAML's, not the value's
  EXPECT_EQ(assigned("Probe.colour", "green").colour, Colour::kGreen);
  EXPECT_NE(assignError("Probe.colour", "blue").find("Probe.colour = blue: must be red or green"), std::string::npos);
}

TEST(OptionTable, AssignmentsApplyInOrderAndNameWhatIsWrong) {
  Probe p;
  OptionTable t;
  bindFlat(t, p);
  const std::set<std::string> keys = t.assign({"Probe.i=1", "Old.i=2", "Probe.x=0.5"}, "cli");
  EXPECT_EQ(p.i, 2);  // a later one wins, an alias names the same field
  EXPECT_EQ(p.x, 0.5);
  EXPECT_EQ(keys, (std::set<std::string>{"Probe.i", "Probe.x"}));
  const std::string unknown = inputErrorOf([&] { t.assign({"Probe.colur=red"}, "cli"); });
  EXPECT_NE(unknown.find("is not a known key (did you mean Probe.colour?)"), std::string::npos) << unknown;
  EXPECT_NE(inputErrorOf([&] { t.assign({"Probe.i"}, "cli"); }).find("must be name=value"), std::string::npos);
  EXPECT_NE(inputErrorOf([&] { t.assign({"Probe.i=[1, 2]"}, "cli"); }).find("must be one scalar value"),
            std::string::npos);
  EXPECT_NE(inputErrorOf([&] { t.assign({"Probe.i="}, "cli"); }).find("must be one scalar value"), std::string::npos);
}

TEST(OptionTable, FlatReaderPrefersTheKeyToItsAliasAndChecksEveryKey) {
  Probe p;
  OptionTable t;
  bindFlat(t, p);
  FlatFileRules rules{{"Viewer."}, {"IMU."}, {{"Probe.x"}}};
  // The alias comes first in the file; the key wins wherever it is.
  const std::set<std::string> given =
      readFlatYaml(t, "%YAML:1.0\nOld.x: 9\nProbe.x:1.5\nViewer.PointSize: 2\nProbe.on: true\n", "f.yaml", rules);
  EXPECT_EQ(p.x, 1.5);
  EXPECT_TRUE(p.on);
  EXPECT_EQ(given, (std::set<std::string>{"Probe.x", "Probe.on"}));
  Probe q;
  OptionTable u;
  bindFlat(u, q);
  readFlatYaml(u, "Old.x: 9\n", "f.yaml", rules);
  EXPECT_EQ(q.x, 9.0);
  auto err = [&](const std::string& text) {
    Probe r;
    OptionTable v;
    bindFlat(v, r);
    return inputErrorOf([&] { readFlatYaml(v, text, "f.yaml", rules); });
  };
  EXPECT_NE(err("Probe.x: 1\nProbe.wdth: 3\n").find("f.yaml:2: Probe.wdth = 3: is not a known key (did you mean "
                                                   "Probe.width?)"),
            std::string::npos);
  EXPECT_NE(err("Probe.x: 1\nProbe.x: 2\n").find("appears twice (also on line 1)"), std::string::npos);
  EXPECT_NE(err("Probe.x: 1\nIMU.NoiseGyro: 1\n").find("not supported here"), std::string::npos);
  EXPECT_NE(err("Probe.x: 1\nProbe.i: 0320\n").find("leading 0"), std::string::npos);
  EXPECT_NE(err("Probe.on: true\n").find("missing required key 'Probe.x'"), std::string::npos);
  EXPECT_NE(err("Probe.x: [1, 2]\n").find("f.yaml:1: Probe.x = [1, 2]: must be a number"), std::string::npos);
  EXPECT_NE(err("").find("must be a YAML map"), std::string::npos);
  EXPECT_NE(err("Probe.x: 1\nProbe.i: 1.5\n").find("f.yaml:2: Probe.i = 1.5"), std::string::npos);
}

TEST(OptionTable, NestedReaderChecksSectionsAndKeys) {
  auto err = [](const std::string& text, bool all) {
    Probe p;
    OptionTable t;
    bindNested(t, p);
    return inputErrorOf([&] { readNestedYaml(t, text, "m.yaml", all); });
  };
  Probe p;
  OptionTable t;
  bindNested(t, p);
  readNestedYaml(t, "a:\n  x: 2.5\n  colour: green\nb: {}\n", "m.yaml", true);
  EXPECT_EQ(p.x, 2.5);
  EXPECT_EQ(p.colour, Colour::kGreen);
  EXPECT_EQ(p.i, 3);  // b: {} keeps its defaults
  EXPECT_NE(err("a: {}\nc: {}\n", false).find("m.yaml:2: section = c: is unknown (known: a, b)"), std::string::npos);
  EXPECT_NE(err("a:\n  sed: 1\n", false).find("a.sed = 1: unknown key (did you mean a.seed?)"), std::string::npos);
  EXPECT_NE(err("a:\n  x: 1\n  x: 2\n", false).find("m.yaml:3: a.x = 2: is given twice"), std::string::npos);
  EXPECT_NE(err("a: {}\na: {}\n", false).find("appears twice"), std::string::npos);
  EXPECT_NE(err("a: {}\n", true).find("missing: b"), std::string::npos);
  EXPECT_NE(err("", true).find("the file is empty"), std::string::npos);
  EXPECT_NE(err("a:\n  x: [1\n", false).find("m.yaml:3: YAML syntax error"), std::string::npos);
  EXPECT_NE(err("b:\n  i: 010x\n", false).find("m.yaml:2: b.i = 010x: must be a 32-bit integer"), std::string::npos);
}

TEST(OptionTable, WrittenFilesReadBackToTheSameValues) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1e6, 1e6);
  for (int trial = 0; trial < 200; ++trial) {
    Probe a;
    a.i = static_cast<int>(rng());
    a.big = static_cast<int64_t>(rng());
    a.seed = rng();
    a.x = trial % 3 == 0 ? u(rng) : (trial % 3 == 1 ? 1.0 / (1 + static_cast<double>(rng() % 1000)) : 5e-324);
    a.on = rng() % 2;
    a.colour = rng() % 2 ? Colour::kGreen : Colour::kRed;
    a.name = trial % 2 ? "PinHole" : "1.0";
    {
      OptionTable t;
      bindFlat(t, a);
      Probe b;
      OptionTable v;
      bindFlat(v, b);
      readFlatYaml(v, writeFlatYaml(t), "flat.yaml", {});
      EXPECT_EQ(b.i, a.i);
      EXPECT_EQ(b.big, a.big);
      EXPECT_EQ(b.seed, a.seed);
      EXPECT_EQ(b.x, a.x);  // exactly: the shortest text that reads back
      EXPECT_EQ(b.on, a.on);
      EXPECT_EQ(b.name, a.name);
      EXPECT_EQ(b.colour, a.colour);
    }
    {
      OptionTable t;
      bindNested(t, a);
      const std::string text = writeNestedYaml(t);
      Probe b;
      OptionTable v;
      bindNested(v, b);
      readNestedYaml(v, text, "nested.yaml", true);
      EXPECT_EQ(b.i, a.i);
      EXPECT_EQ(b.big, a.big);
      EXPECT_EQ(b.seed, a.seed);
      EXPECT_EQ(b.x, a.x);
      EXPECT_EQ(b.on, a.on);
      EXPECT_EQ(b.colour, a.colour);
      // Sections and keys sorted by name.
      EXPECT_EQ(text.find("a:\n  colour: "), 0u) << text;
      EXPECT_LT(text.find("  seed: "), text.find("  x: "));
      EXPECT_LT(text.find("b:\n"), text.find("  big: "));
    }
  }
}

TEST(OptionTable, HelpListsEveryKeyWithItsDefaultTypeAndAliases) {
  Probe p;
  OptionTable t;
  bindFlat(t, p);
  const std::string help = describeOptions(t);
  EXPECT_NE(help.find("Probe.i = 3"), std::string::npos) << help;
  EXPECT_NE(help.find("(integer) an int [also: Old.i]"), std::string::npos) << help;
  EXPECT_NE(help.find("Probe.colour = red"), std::string::npos) << help;
  EXPECT_NE(help.find("(one of red | green)"), std::string::npos) << help;
  EXPECT_NE(help.find("Probe.name = \"PinHole\""), std::string::npos) << help;
  size_t lines = 0;
  for (char c : help) lines += c == '\n';
  EXPECT_EQ(lines, t.fields().size());
}

TEST(OptionTable, NormalizeOpenCvYamlOnlyTouchesKeyColonValue) {
  EXPECT_EQ(normalizeOpenCvYaml("%YAML:1.0\na.b:2\nc: 3\nd: \"x:y\"\n# e:f\n  g:h\nurl: http://x\n"),
            "\na.b: 2\nc: 3\nd: \"x:y\"\n# e:f\n  g:h\nurl: http://x\n");
  EXPECT_EQ(normalizeOpenCvYaml("k:v"), "k: v");
  EXPECT_EQ(normalizeOpenCvYaml("k:\n"), "k:\n");
}

}  // namespace
}  // namespace geogs
