// Reading YAML mappings into option structs with errors that name the field,
// and writing the structs' option tables back (WriteOptionFields).
//
//   YamlFields f(node, "config.yaml: pipeline.motion");
//   CVBAR_RETURN_IF_ERROR(f.Get("history_x", &opts.history_x));
//   CVBAR_RETURN_IF_ERROR(f.Get("delta1", &opts.delta1));
//   CVBAR_RETURN_IF_ERROR(f.NoOthers());   // a typo'd key is an error, not ignored
//
// A missing key leaves the default in place; a key of the wrong type gives
// "config.yaml: pipeline.motion.history_x: expected an integer".
//
// A struct with an option table (server/base/option_table.h) is read from
// its table, every key at once:
//   CVBAR_RETURN_IF_ERROR(ReadOptionFields(f, &config.v4l2));
// and written from it into a mapping, which ReadOptionFields reads back to
// the same values:
//   WriteOptionFields(config.v4l2, root["source"]["v4l2"]);
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include "server/base/option_table.h"
#include "server/base/status.h"

namespace cvbar {

class YamlFields {
 public:
  // A null node reads as an empty mapping; anything but a mapping is an error
  // reported by ok().
  YamlFields(const YAML::Node& node, std::string where) : node_(node), where_(std::move(where)) {}

  Status ok() const {
    if (node_.IsDefined() && !node_.IsNull() && !node_.IsMap())
      return InvalidArgument(where_ + ": expected a mapping of fields");
    return OkStatus();
  }
  bool Has(const char* key) const { return static_cast<bool>(Node(key)); }
  // The value of key, or an undefined node. Const access: a lookup never
  // inserts the key.
  YAML::Node Node(const char* key) const {
    seen_.insert(key);
    if (!node_.IsDefined() || !node_.IsMap()) return YAML::Node(YAML::NodeType::Undefined);
    const YAML::Node& map = node_;
    YAML::Node v = map[key];
    if (!v.IsDefined() || v.IsNull()) return YAML::Node(YAML::NodeType::Undefined);
    return v;
  }
  std::string Where(const std::string& key) const {
    return where_.empty() ? key : where_ + "." + key;
  }

  template <typename T>
  Status Get(const char* key, T* out) const {
    CVBAR_RETURN_IF_ERROR(ok());
    const YAML::Node n = Node(key);
    if (!n) return OkStatus();
    try {
      *out = n.as<T>();
    } catch (const YAML::Exception&) {
      return InvalidArgument(Where(key) + ": expected " + TypeName<T>());
    }
    return OkStatus();
  }
  template <typename T>
  Status Require(const char* key, T* out) const {
    if (!Has(key)) return InvalidArgument(Where(key) + ": missing");
    return Get(key, out);
  }

  // Fails on the first key that no Get/Has/Node asked for.
  Status NoOthers() const {
    CVBAR_RETURN_IF_ERROR(ok());
    if (!node_.IsDefined() || !node_.IsMap()) return OkStatus();
    for (const auto& kv : node_) {
      const std::string key = kv.first.as<std::string>();
      if (!seen_.count(key)) return InvalidArgument(Where(key) + ": unknown field");
    }
    return OkStatus();
  }

 private:
  template <typename T>
  static std::string TypeName() {
    if constexpr (std::is_same_v<T, bool>)
      return "true or false";
    else if constexpr (std::is_integral_v<T>)
      return "an integer";
    else if constexpr (std::is_floating_point_v<T>)
      return "a number";
    else if constexpr (std::is_same_v<T, std::string>)
      return "a string";
    else
      return "a list";
  }

  const YAML::Node node_;
  std::string where_;
  mutable std::set<std::string> seen_;
};

// Reads every key of S's option table from f into *section (a missing key
// keeps the value there); the caller adds its own keys and then calls
// f.NoOthers(). Errors as YamlFields::Get ("...: expected a number"); the
// ranges are checked later, by CheckOptionFields in the struct's Check(),
// which every other way of setting the options goes through too.
template <typename S>
Status ReadOptionFields(const YamlFields& f, S* section) {
  for (const OptionField<S>& field : OptionFieldsOf<S>())
    CVBAR_RETURN_IF_ERROR(
        std::visit([&](auto m) { return f.Get(field.key, &(section->*m)); }, field.member));
  return OkStatus();
}

// Sets every key of S's table in the mapping `node` (a node of a tree:
// written in place; a key there is replaced) to its value in `section`, as
// OptionText (numbers in their shortest exact form, booleans true / false,
// strings as they are: the emitter quotes those that need it).
template <typename S>
void WriteOptionFields(const S& section, YAML::Node node) {
  for (const OptionField<S>& field : OptionFieldsOf<S>())
    node[field.key] = std::visit([&](auto m) { return OptionText(section.*m); }, field.member);
}

}  // namespace cvbar
