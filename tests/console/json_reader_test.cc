// The console's JSON reader: valid documents, the typed getters' checks,
// and hostile input (depth, bad escapes, trailing text) refused with a
// message naming the byte.
#include "server/console/json_reader.h"

#include <gtest/gtest.h>

namespace cvbar {
namespace {

TEST(JsonReader, ReadsNestedDocument) {
  Result<JsonValue> v = ParseJson(
      R"( {"type":"watch","views":[{"camera":1,"view":"colour","blobs":true},{"x":-2.5e1}],
           "name":"a\"b\u00e9\ud83d\ude00","none":null} )");
  ASSERT_TRUE(v.ok()) << v.status().message();
  EXPECT_EQ(v->GetString("type", 16).value(), "watch");
  const JsonValue* views = v->Find("views");
  ASSERT_NE(views, nullptr);
  ASSERT_EQ(views->items().size(), 2u);
  EXPECT_EQ(views->items()[0].GetInt("camera", 0, 3).value(), 1);
  EXPECT_TRUE(views->items()[0].GetBoolOr("blobs", false).value());
  EXPECT_DOUBLE_EQ(views->items()[1].GetNumber("x", -100, 100).value(), -25.0);
  EXPECT_EQ(v->GetString("name", 64).value(), "a\"b\xC3\xA9\xF0\x9F\x98\x80");
  EXPECT_EQ(v->Find("none")->type(), JsonValue::Type::kNull);
  EXPECT_EQ(v->Find("absent"), nullptr);
}

TEST(JsonReader, GettersNameTheFieldAndRange) {
  Result<JsonValue> v = ParseJson(R"({"camera":7,"x":1.5,"s":"long string","b":1})");
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(v->GetInt("camera", 0, 1).status().message(),
            "camera: must be an integer in [0, 1], not 7");
  EXPECT_EQ(v->GetInt("x", 0, 10).status().message(), "x: must be an integer in [0, 10], not 1.5");
  EXPECT_EQ(v->GetInt("y", 0, 10).status().message(), "y: missing (must be an integer in [0, 10])");
  EXPECT_EQ(v->GetIntOr("y", 0, 10, 4).value(), 4);
  EXPECT_EQ(v->GetString("s", 4).status().message(), "s: longer than 4 bytes");
  EXPECT_EQ(v->GetString("camera", 4).status().message(), "camera: must be a string");
  EXPECT_EQ(v->GetBoolOr("b", false).status().message(), "b: must be true or false");
}

TEST(JsonReader, RefusesMalformedAndHostileInput) {
  for (const char* bad :
       {"", "{", "{\"a\":}", "{\"a\":1,}", "[1,2", "[01]", "{\"a\" 1}", "\"\\x\"", "\"\\ud800\"",
        "\"\\udc00\"", "\"a\nb\"", "nul", "1 2", "{\"a\":1e999}", "-", "1.", "[1e]"}) {
    Result<JsonValue> v = ParseJson(bad);
    EXPECT_FALSE(v.ok()) << bad;
    if (!v.ok()) EXPECT_EQ(v.status().message().rfind("json: ", 0), 0u) << v.status().message();
  }
  std::string deep(kMaxJsonDepth, '[');
  deep += std::string(kMaxJsonDepth, ']');
  EXPECT_TRUE(ParseJson(deep).ok());
  std::string deeper(kMaxJsonDepth + 1, '[');
  deeper += std::string(kMaxJsonDepth + 1, ']');
  Result<JsonValue> v = ParseJson(deeper);
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().message(), "json: nested deeper than 16 at byte 16");
  // A million opening brackets fail at the bound, not on the stack.
  EXPECT_FALSE(ParseJson(std::string(1 << 20, '[')).ok());
}

}  // namespace
}  // namespace cvbar
