// Node(): a WorldNode for the world-model and sink tests, by name, kind
// ("real" or "virtual"), parent and the tracked object it follows.
#pragma once

#include <string>
#include <utility>

#include "server/trackd/world_model.h"

namespace cvbar::trackdtest {

inline WorldNode Node(std::string name, std::string kind, std::string parent = "",
                      std::string object = "") {
  WorldNode n;
  n.name = std::move(name);
  n.kind = std::move(kind);
  n.parent = std::move(parent);
  n.tracked_object = std::move(object);
  return n;
}

}  // namespace cvbar::trackdtest
