// Option tables: every numeric, boolean and string option of an options
// struct declared once, as one row (key, member, unit and physical range,
// whether it may change at run time, help), from which its reading from the
// config file (server/trackd/yaml_fields.h, ReadOptionFields), its range check
// (CheckOptionFields), its run-time parameter (server/trackd/parameters.h)
// and its row of the documentation's config table (OptionFieldsMarkdown;
// cvbar-trackd --print-config-table) come, so none of them can drift from
// the others.
//
// A module specialises OptionFieldsOf<S>() for its structs, declares the
// specialisation in the struct's header and defines it in its .cc:
//
//   // frame_source.h
//   template <>
//   const std::vector<OptionField<V4l2SourceConfig>>& OptionFieldsOf();
//   // frame_source.cc
//   template <>
//   const std::vector<OptionField<V4l2SourceConfig>>& OptionFieldsOf() {
//     using O = V4l2SourceConfig;
//     static const std::vector<OptionField<O>> f = {
//         // A ring shorter than 2 drops every other frame; 32 is half a second at 60 Hz.
//         {"buffers", &O::buffers, {2, 32, "buffers"}, kFileOnly, "mmap buffers per camera"},
//     };
//     return f;
//   }
//   // any Check():
//   CVBAR_RETURN_IF_ERROR(CheckOptionFields("source.v4l2", v4l2));
//   // -> "source.v4l2.buffers: must be in [2, 32] buffers, not 64"
//
// The ranges are what the physics allows, not what the code survives; the
// reason for each is written beside its row. Relations between fields
// (min <= max, an even width) stay in the struct's Check(), after the ranges.
#pragma once

#include <charconv>
#include <cstdint>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

// The shortest text that reads back as v: "0.001", "1e+09", "nan".
inline std::string OptionText(bool v) { return v ? "true" : "false"; }
inline std::string OptionText(int v) { return std::to_string(v); }
inline std::string OptionText(int64_t v) { return std::to_string(v); }
inline std::string OptionText(const std::string& v) { return v; }
inline std::string OptionText(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);  // shortest round-trip form
  return std::string(buf, r.ptr);
}

// The valid values of a numeric option, in its unit: [lo, hi], either end
// open when lo_open / hi_open ("(0, 1] m").
struct OptionRange {
  double lo = 0;
  double hi = 0;
  const char* unit = "";
  bool lo_open = false;
  bool hi_open = false;
  bool Contains(double v) const {  // false for NaN
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  std::string Text() const {  // "[1, 255] grey levels"
    std::string s =
        (lo_open ? "(" : "[") + OptionText(lo) + ", " + OptionText(hi) + (hi_open ? ")" : "]");
    if (*unit) s += std::string(" ") + unit;
    return s;
  }
};

inline constexpr bool kRuntime = true;    // a run-time parameter (cvbar-pose set)
inline constexpr bool kFileOnly = false;  // read from the config file only
inline constexpr OptionRange kBool{};     // booleans have no range
inline constexpr OptionRange kText{};     // nor have strings (their Check() tests them)

// One row of the table: an option of the struct S.
template <typename S>
struct OptionField {
  const char* key;
  std::variant<bool S::*, int S::*, int64_t S::*, double S::*, std::string S::*> member;
  OptionRange range;  // numeric fields only
  bool runtime;       // kRuntime or kFileOnly
  const char* help;
  // A number, which has a range (not a bool or a string).
  bool Numeric() const {
    return !std::holds_alternative<bool S::*>(member) &&
           !std::holds_alternative<std::string S::*>(member);
  }
};

// The table of S, in the order of the struct; specialised per struct (above).
template <typename S>
const std::vector<OptionField<S>>& OptionFieldsOf();

// Every numeric field of S's table against its range; names the first one
// outside by where + "." + key (key alone when where is empty):
// "source.v4l2.width: must be in [16, 4096] pixels, not 100000".
template <typename S>
Status CheckOptionFields(const std::string& where, const S& s) {
  for (const OptionField<S>& f : OptionFieldsOf<S>()) {
    if (!f.Numeric()) continue;
    const double v = std::visit(
        [&](auto m) -> double {
          if constexpr (std::is_arithmetic_v<std::remove_cvref_t<decltype(s.*m)>>)
            return static_cast<double>(s.*m);
          return 0;  // not reached: strings are not Numeric()
        },
        f.member);
    if (!f.range.Contains(v))
      return InvalidArgument((where.empty() ? "" : where + ".") + f.key + ": must be in " +
                             f.range.Text() + ", not " +
                             std::visit([&](auto m) { return OptionText(s.*m); }, f.member));
  }
  return OkStatus();
}

// The header of the markdown table OptionFieldsMarkdown fills.
inline const char kOptionTableMarkdownHeader[] =
    "| key | default | unit | range | `cvbar-pose set` | meaning |\n"
    "|---|---|---|---|---|---|\n";

// One markdown row per field of S's table, in its order: the key (prefix +
// key), its value in `defaults` (a string as code, empty when empty), its
// unit, its range without the unit ("bool", "text" for the others), "yes"
// when it is a run-time parameter, its help.
// A '|' in a help text is escaped. Under kOptionTableMarkdownHeader:
//   | `network.port` | 7700 |  | [0, 65535] |  | TCP port (0: any free port) |
template <typename S>
std::string OptionFieldsMarkdown(const std::string& prefix, const S& defaults) {
  std::string out;
  for (const OptionField<S>& f : OptionFieldsOf<S>()) {
    OptionRange unitless = f.range;
    unitless.unit = "";
    const std::string range = f.Numeric()                                   ? unitless.Text()
                              : std::holds_alternative<bool S::*>(f.member) ? "bool"
                                                                            : "text";
    std::string value = std::visit([&](auto m) { return OptionText(defaults.*m); }, f.member);
    if (std::holds_alternative<std::string S::*>(f.member) && !value.empty())
      value = "`" + value + "`";
    std::string help;
    for (const char* c = f.help; *c; ++c) {
      if (*c == '|') help += '\\';
      help += *c;
    }
    out += "| `" + prefix + f.key + "` | " + value + " | " + f.range.unit + " | " + range + " | " +
           (f.runtime ? "yes" : "") + " | " + help + " |\n";
  }
  return out;
}

}  // namespace cvbar
