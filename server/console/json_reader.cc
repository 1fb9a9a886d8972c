// The console's JSON reader: a recursive-descent parser with a depth bound,
// and the typed getters that validate fields as handlers read them.
#include "server/console/json_reader.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace cvbar {

class JsonParser {
 public:
  explicit JsonParser(std::string_view text) : s_(text) {}

  Result<JsonValue> ParseDocument() {
    JsonValue v;
    CVBAR_RETURN_IF_ERROR(Value(&v, 0));
    SkipSpace();
    if (i_ != s_.size()) return Error("unexpected text after the value");
    return v;
  }

 private:
  Status Error(const std::string& what) const {
    return InvalidArgument("json: " + what + " at byte " + std::to_string(i_));
  }
  void SkipSpace() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' || s_[i_] == '\r'))
      ++i_;
  }
  bool Literal(std::string_view word) {
    if (s_.substr(i_, word.size()) != word) return false;
    i_ += word.size();
    return true;
  }

  Status Value(JsonValue* v, int depth) {
    SkipSpace();
    if (i_ >= s_.size()) return Error("unexpected end");
    const char c = s_[i_];
    if (c == '{' || c == '[') {
      if (depth >= kMaxJsonDepth)
        return Error("nested deeper than " + std::to_string(kMaxJsonDepth));
      return c == '{' ? Object(v, depth + 1) : Array(v, depth + 1);
    }
    if (c == '"') {
      v->type_ = JsonValue::Type::kString;
      return String(&v->string_);
    }
    if (Literal("true") || Literal("false")) {
      v->type_ = JsonValue::Type::kBool;
      v->bool_ = s_[i_ - 1] == 'e' && s_[i_ - 2] == 'u';
      return OkStatus();
    }
    if (Literal("null")) return OkStatus();
    return Number(v);
  }

  Status Object(JsonValue* v, int depth) {
    v->type_ = JsonValue::Type::kObject;
    ++i_;  // {
    SkipSpace();
    if (i_ < s_.size() && s_[i_] == '}') {
      ++i_;
      return OkStatus();
    }
    while (true) {
      SkipSpace();
      if (i_ >= s_.size() || s_[i_] != '"') return Error("expected a key");
      std::string key;
      CVBAR_RETURN_IF_ERROR(String(&key));
      SkipSpace();
      if (i_ >= s_.size() || s_[i_] != ':') return Error("expected ':'");
      ++i_;
      JsonValue member;
      CVBAR_RETURN_IF_ERROR(Value(&member, depth));
      v->members_[std::move(key)] = std::move(member);
      SkipSpace();
      if (i_ < s_.size() && s_[i_] == ',') {
        ++i_;
        continue;
      }
      if (i_ < s_.size() && s_[i_] == '}') {
        ++i_;
        return OkStatus();
      }
      return Error("expected ',' or '}'");
    }
  }

  Status Array(JsonValue* v, int depth) {
    v->type_ = JsonValue::Type::kArray;
    ++i_;  // [
    SkipSpace();
    if (i_ < s_.size() && s_[i_] == ']') {
      ++i_;
      return OkStatus();
    }
    while (true) {
      JsonValue item;
      CVBAR_RETURN_IF_ERROR(Value(&item, depth));
      v->items_.push_back(std::move(item));
      SkipSpace();
      if (i_ < s_.size() && s_[i_] == ',') {
        ++i_;
        continue;
      }
      if (i_ < s_.size() && s_[i_] == ']') {
        ++i_;
        return OkStatus();
      }
      return Error("expected ',' or ']'");
    }
  }

  Status Hex4(uint32_t* out) {
    if (i_ + 4 > s_.size()) return Error("short \\u escape");
    uint32_t u = 0;
    for (int k = 0; k < 4; ++k) {
      const char h = s_[i_++];
      u <<= 4;
      if (h >= '0' && h <= '9')
        u |= h - '0';
      else if (h >= 'a' && h <= 'f')
        u |= h - 'a' + 10;
      else if (h >= 'A' && h <= 'F')
        u |= h - 'A' + 10;
      else
        return Error("bad \\u escape");
    }
    *out = u;
    return OkStatus();
  }

  static void AppendUtf8(uint32_t cp, std::string* out) {
    if (cp < 0x80) {
      out->push_back(static_cast<char>(cp));
    } else if (cp < 0x800) {
      out->push_back(static_cast<char>(0xC0 | (cp >> 6)));
      out->push_back(static_cast<char>(0x80 | (cp & 0x3F)));
    } else if (cp < 0x10000) {
      out->push_back(static_cast<char>(0xE0 | (cp >> 12)));
      out->push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
      out->push_back(static_cast<char>(0x80 | (cp & 0x3F)));
    } else {
      out->push_back(static_cast<char>(0xF0 | (cp >> 18)));
      out->push_back(static_cast<char>(0x80 | ((cp >> 12) & 0x3F)));
      out->push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
      out->push_back(static_cast<char>(0x80 | (cp & 0x3F)));
    }
  }

  Status String(std::string* out) {
    ++i_;  // opening quote
    while (true) {
      if (i_ >= s_.size()) return Error("unterminated string");
      const unsigned char c = static_cast<unsigned char>(s_[i_++]);
      if (c == '"') return OkStatus();
      if (c < 0x20) return Error("control character in a string");
      if (c != '\\') {
        out->push_back(static_cast<char>(c));
        continue;
      }
      if (i_ >= s_.size()) return Error("unterminated string");
      const char e = s_[i_++];
      switch (e) {
        case '"':
          out->push_back('"');
          break;
        case '\\':
          out->push_back('\\');
          break;
        case '/':
          out->push_back('/');
          break;
        case 'b':
          out->push_back('\b');
          break;
        case 'f':
          out->push_back('\f');
          break;
        case 'n':
          out->push_back('\n');
          break;
        case 'r':
          out->push_back('\r');
          break;
        case 't':
          out->push_back('\t');
          break;
        case 'u': {
          uint32_t cp = 0;
          CVBAR_RETURN_IF_ERROR(Hex4(&cp));
          if (cp >= 0xDC00 && cp <= 0xDFFF) return Error("lone low surrogate");
          if (cp >= 0xD800 && cp <= 0xDBFF) {
            uint32_t low = 0;
            if (!Literal("\\u")) return Error("lone high surrogate");
            CVBAR_RETURN_IF_ERROR(Hex4(&low));
            if (low < 0xDC00 || low > 0xDFFF) return Error("lone high surrogate");
            cp = 0x10000 + ((cp - 0xD800) << 10) + (low - 0xDC00);
          }
          AppendUtf8(cp, out);
          break;
        }
        default:
          return Error("bad escape");
      }
    }
  }

  Status Number(JsonValue* v) {
    // JSON's grammar: -?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?
    const size_t start = i_;
    auto digits = [this] {
      const size_t from = i_;
      while (i_ < s_.size() && s_[i_] >= '0' && s_[i_] <= '9') ++i_;
      return i_ > from;
    };
    if (i_ < s_.size() && s_[i_] == '-') ++i_;
    if (i_ < s_.size() && s_[i_] == '0') {
      ++i_;
    } else if (!digits()) {
      i_ = start;
      return Error("unexpected character");
    }
    if (i_ < s_.size() && s_[i_] == '.') {
      ++i_;
      if (!digits()) return Error("bad number");
    }
    if (i_ < s_.size() && (s_[i_] == 'e' || s_[i_] == 'E')) {
      ++i_;
      if (i_ < s_.size() && (s_[i_] == '+' || s_[i_] == '-')) ++i_;
      if (!digits()) return Error("bad number");
    }
    const std::string text(s_.substr(start, i_ - start));
    v->type_ = JsonValue::Type::kNumber;
    v->number_ = std::strtod(text.c_str(), nullptr);
    if (!std::isfinite(v->number_)) return Error("number out of range");
    return OkStatus();
  }

  std::string_view s_;
  size_t i_ = 0;
};

Result<JsonValue> ParseJson(std::string_view text) { return JsonParser(text).ParseDocument(); }

const JsonValue* JsonValue::Find(const std::string& key) const {
  if (type_ != Type::kObject) return nullptr;
  auto it = members_.find(key);
  return it == members_.end() ? nullptr : &it->second;
}

namespace {

std::string Shown(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

}  // namespace

Result<int> JsonValue::GetInt(const std::string& key, int min, int max) const {
  const JsonValue* v = Find(key);
  const std::string range =
      "must be an integer in [" + std::to_string(min) + ", " + std::to_string(max) + "]";
  if (v == nullptr) return InvalidArgument(key + ": missing (" + range + ")");
  if (v->type_ != Type::kNumber) return InvalidArgument(key + ": " + range + ", not a number");
  const double d = v->number_;
  if (d != std::floor(d) || d < min || d > max)
    return InvalidArgument(key + ": " + range + ", not " + Shown(d));
  return static_cast<int>(d);
}

Result<int> JsonValue::GetIntOr(const std::string& key, int min, int max, int fallback) const {
  if (Find(key) == nullptr) return fallback;
  return GetInt(key, min, max);
}

Result<double> JsonValue::GetNumber(const std::string& key, double min, double max) const {
  const JsonValue* v = Find(key);
  const std::string range = "must be a number in [" + Shown(min) + ", " + Shown(max) + "]";
  if (v == nullptr) return InvalidArgument(key + ": missing (" + range + ")");
  if (v->type_ != Type::kNumber) return InvalidArgument(key + ": " + range + ", not a number");
  if (v->number_ < min || v->number_ > max)
    return InvalidArgument(key + ": " + range + ", not " + Shown(v->number_));
  return v->number_;
}

Result<std::string> JsonValue::GetString(const std::string& key, size_t max_chars) const {
  const JsonValue* v = Find(key);
  if (v == nullptr) return InvalidArgument(key + ": missing (a string)");
  if (v->type_ != Type::kString) return InvalidArgument(key + ": must be a string");
  if (v->string_.size() > max_chars)
    return InvalidArgument(key + ": longer than " + std::to_string(max_chars) + " bytes");
  return v->string_;
}

Result<std::string> JsonValue::GetStringOr(const std::string& key, size_t max_chars,
                                           const std::string& fallback) const {
  if (Find(key) == nullptr) return fallback;
  return GetString(key, max_chars);
}

Result<bool> JsonValue::GetBoolOr(const std::string& key, bool fallback) const {
  const JsonValue* v = Find(key);
  if (v == nullptr) return fallback;
  if (v->type_ != Type::kBool) return InvalidArgument(key + ": must be true or false");
  return v->bool_;
}

}  // namespace cvbar
