// Shared by the scene tests: the message a scene text is refused with.
#pragma once

#include "vlic/scene/scene_desc.h"

#include <string>

namespace vlic::test {

/// SceneError's message for `json`, or "" when it parses.
inline std::string scene_error_of(const std::string& json) {
  try {
    (void)scene::parse_scene(json);
  } catch (const scene::SceneError& e) {
    return e.what();
  }
  return "";
}

}  // namespace vlic::test
