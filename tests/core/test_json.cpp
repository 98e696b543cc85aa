#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "core/json.h"

namespace geogs {
namespace {

TEST(JsonWriter, EscapesAndNests) {
  JsonWriter w;
  w.beginObject().field("s", std::string("a\"b\\c\n\x01")).field("n", 3).field("x", 0.5);
  w.field("nan", std::nan("")).array("v", std::vector<int>{1, 2}).key("o").beginObject().endObject().endObject();
  EXPECT_EQ(w.str(), "{\"s\":\"a\\\"b\\\\c\\n\\u0001\",\"n\":3,\"x\":0.5,\"nan\":null,\"v\":[1,2],\"o\":{}}");
}

TEST(JsonWriter, PrettyIsOneMemberPerLine) {
  JsonWriter w(true);
  w.beginObject().field("a", 1).key("b").beginArray().value(true).null().endArray().endObject();
  EXPECT_EQ(w.str(), "{\n  \"a\": 1,\n  \"b\": [\n    true,\n    null\n  ]\n}");
}

TEST(JsonWriter, MisuseIsALogicError) {
  JsonWriter w;
  EXPECT_THROW(w.beginObject().value(1), std::logic_error);  // a value in an object needs a key
  JsonWriter a;
  EXPECT_THROW(a.beginArray().key("k"), std::logic_error);  // no keys in arrays
  JsonWriter e;
  EXPECT_THROW(e.endObject(), std::logic_error);
}

TEST(JsonWriter, FieldReadersFindWhatTheWriterWrote) {
  JsonWriter w(true);
  w.beginObject().field("dataset", std::string("tum")).field("path", std::string("a \"b\"")).field("psnr", 27.125);
  w.key("lpips").null().endObject();
  const std::string j = w.str();
  EXPECT_EQ(jsonStringField(j, "dataset").value_or(""), "tum");
  EXPECT_EQ(jsonStringField(j, "path").value_or(""), "a \"b\"");
  EXPECT_DOUBLE_EQ(jsonNumberField(j, "psnr").value_or(0), 27.125);
  EXPECT_FALSE(jsonNumberField(j, "lpips").has_value());
  EXPECT_FALSE(jsonStringField(j, "missing").has_value());
  EXPECT_FALSE(jsonStringField(j, "psnr").has_value());  // a number is not a string
  // Only top-level members, and only of a JSON object.
  EXPECT_FALSE(jsonNumberField("{\"a\": {\"b\": 1}}", "b").has_value());
  EXPECT_FALSE(jsonNumberField("[1, 2]", "a").has_value());
  EXPECT_FALSE(jsonNumberField("{\"a\": 1", "a").has_value());  // truncated text
}

TEST(Json, DoublesReadBackBitForBit) {
  // Written numbers are the shortest text that parses to the same double, so any double survives a round trip.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> mantissa(-1.0, 1.0);
  std::uniform_int_distribution<int> exponent(-300, 300);
  for (int i = 0; i < 2000; ++i) {
    const double d = std::ldexp(mantissa(rng), exponent(rng));
    JsonWriter w;
    w.beginObject().field("d", d).endObject();
    const auto back = jsonNumberField(w.str(), "d");
    ASSERT_TRUE(back.has_value()) << w.str();
    EXPECT_EQ(*back, d) << w.str();
  }
  for (double d : {0.0, -0.0, 1e-320, std::numeric_limits<double>::max(), std::numeric_limits<double>::min()}) {
    JsonWriter w;
    w.beginObject().field("d", d).endObject();
    EXPECT_EQ(jsonNumberField(w.str(), "d").value_or(1.5), d) << w.str();
  }
}

TEST(Json, FloatsAreWrittenAsTheirShortestText) {
  JsonWriter w;
  w.beginObject().field("f", 0.1f).field("g", 1.0f / 3.0f).field("inf", std::numeric_limits<float>::infinity());
  w.endObject();
  EXPECT_EQ(w.str(), "{\"f\":0.1,\"g\":0.33333334,\"inf\":null}");
  // ... and that text still reads back to the same float.
  EXPECT_EQ(static_cast<float>(jsonNumberField(w.str(), "g").value_or(0)), 1.0f / 3.0f);
}

TEST(Json, RoundedNumbersAreWrittenAsRounded) {
  JsonWriter w;
  w.beginObject().field("ms", jsonRounded(12.3456789, 3)).field("sum", jsonRounded(0.1 + 0.2, 2));
  w.field("big", jsonRounded(1e300, 4)).field("neg", jsonRounded(-2.5e-7, 3)).endObject();
  EXPECT_EQ(w.str(), "{\"ms\":12.346,\"sum\":0.3,\"big\":1e+300,\"neg\":0.0}");
}

TEST(Json, InvalidUtf8IsReplacedNotFatal) {
  JsonWriter w;
  w.beginObject().field("path", std::string("/data/caf\xe9.png")).endObject();
  EXPECT_EQ(w.str(), "{\"path\":\"/data/caf\xef\xbf\xbd.png\"}");  // U+FFFD for the Latin-1 byte
}

}  // namespace
}  // namespace geogs
