// KEY=VALUE settings over a config (cvbar-trackd --set), bound through the
// option tables: a key finds its section by ForEachConfigSection (or an
// object's filter by name), its value is read as the config file reads it
// (ReadOptionFields on a one-key mapping) and the result gets the file's
// checks (CheckConfig), so the rules and the messages are the file's.
#include <yaml-cpp/yaml.h>

#include "server/trackd/config.h"
#include "server/trackd/yaml_fields.h"

namespace cvbar {

namespace {

constexpr char kWhere[] = "--set: ";

// Reads `leaf: value` into section through its table; "unknown field"
// when the table has no such key.
template <typename S>
Status ReadSetting(const std::string& where, const std::string& leaf, const YAML::Node& value,
                   S* section) {
  YAML::Node one(YAML::NodeType::Map);
  one[leaf] = value;
  const YamlFields f(one, where);
  CVBAR_RETURN_IF_ERROR(ReadOptionFields(f, section));
  Status s = f.NoOthers();
  if (!s.ok())
    return InvalidArgument(s.message() +
                           " (--set takes the keys of cvbar-trackd --print-config-table)");
  return OkStatus();
}

// One KEY=VALUE into *c, unchecked.
Status ApplySetting(const std::string& setting, DaemonConfig* c) {
  const size_t eq = setting.find('=');
  if (eq == std::string::npos || eq == 0)
    return InvalidArgument("'" + setting + "': expected KEY=VALUE");
  const std::string key = setting.substr(0, eq);
  const size_t dot = key.rfind('.');
  const std::string where = dot == std::string::npos ? "" : key.substr(0, dot);
  const std::string leaf = dot == std::string::npos ? key : key.substr(dot + 1);
  YAML::Node value;
  try {
    value = YAML::Load(setting.substr(eq + 1));
  } catch (const YAML::Exception& e) {
    return InvalidArgument(key + ": " + e.msg);
  }
  bool found = false;
  CVBAR_RETURN_IF_ERROR(ForEachConfigSection(*c, [&](const std::string& w, auto& section) {
    if (found || w != where) return OkStatus();
    found = true;
    return ReadSetting(where, leaf, value, &section);
  }));
  for (ObjectSpec& o : c->tracker.objects) {
    if (found || where != "objects." + o.name + ".filter") continue;
    found = true;
    CVBAR_RETURN_IF_ERROR(ReadSetting(where, leaf, value, &o.filter));
  }
  if (!found)
    return InvalidArgument(key +
                           ": unknown field (--set takes the keys of cvbar-trackd "
                           "--print-config-table)");
  return OkStatus();
}

}  // namespace

Status ApplyConfigSettings(const std::vector<std::string>& settings, DaemonConfig* config) {
  DaemonConfig c = *config;
  for (const std::string& setting : settings) {
    Status s = ApplySetting(setting, &c);
    if (!s.ok()) return InvalidArgument(kWhere + s.message());
  }
  if (Status s = CheckConfig(c); !s.ok()) return InvalidArgument(kWhere + s.message());
  *config = std::move(c);
  return OkStatus();
}

}  // namespace cvbar
