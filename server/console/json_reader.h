// JsonValue: a small JSON reader for the console's request bodies and
// WebSocket messages (the writer is server/base/json.h).
//
// Input comes from browsers, so the parser is strict and bounded: RFC 8259
// syntax only (no comments, no trailing commas), at most kMaxJsonDepth
// nested arrays and objects, strings with \uXXXX escapes (surrogate pairs
// joined; a lone surrogate is an error), numbers as doubles. The caller
// bounds the text's length (the server's max_body_bytes). Errors say what
// and where: "json: expected ':' at byte 12".
//
// Fields are read with the typed getters, which name the field and its
// range in their errors, so a handler validates as it reads:
//   CVBAR_ASSIGN_OR_RETURN(JsonValue body, ParseJson(request.body));
//   CVBAR_ASSIGN_OR_RETURN(int camera, body.GetInt("camera", 0, cameras - 1));
//   // "camera: must be an integer in [0, 1], not 7"
#pragma once

#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

constexpr int kMaxJsonDepth = 16;

class JsonValue {
 public:
  enum class Type { kNull, kBool, kNumber, kString, kArray, kObject };

  Type type() const { return type_; }
  bool is_object() const { return type_ == Type::kObject; }
  bool is_array() const { return type_ == Type::kArray; }
  bool boolean() const { return bool_; }
  double number() const { return number_; }
  const std::string& string() const { return string_; }
  const std::vector<JsonValue>& items() const { return items_; }  // arrays
  // Objects: the member named key, or null when absent (or not an object).
  const JsonValue* Find(const std::string& key) const;

  // Typed members of an object. Missing, of another type or out of range:
  // INVALID_ARGUMENT naming the key ("x: must be an integer in [0, 639], not
  // 700"). The *Or forms return `fallback` when the key is absent.
  Result<int> GetInt(const std::string& key, int min, int max) const;
  Result<int> GetIntOr(const std::string& key, int min, int max, int fallback) const;
  Result<double> GetNumber(const std::string& key, double min, double max) const;
  Result<std::string> GetString(const std::string& key, size_t max_chars) const;
  Result<std::string> GetStringOr(const std::string& key, size_t max_chars,
                                  const std::string& fallback) const;
  Result<bool> GetBoolOr(const std::string& key, bool fallback) const;

 private:
  friend class JsonParser;
  Type type_ = Type::kNull;
  bool bool_ = false;
  double number_ = 0.0;
  std::string string_;
  std::vector<JsonValue> items_;
  std::map<std::string, JsonValue> members_;  // a key given twice: the last
};

// The whole text must be one value (whitespace around it allowed).
Result<JsonValue> ParseJson(std::string_view text);

}  // namespace cvbar
