#include "vlic/client_web/assets.h"

#include <algorithm>

namespace vlic::client_web {

const Asset* find_asset(std::string_view target) {
  if (const auto q = target.find_first_of("?#"); q != std::string_view::npos) target = target.substr(0, q);
  if (target == "/") target = "/index.html";
  const auto all = assets();
  const auto it = std::find_if(all.begin(), all.end(), [&](const Asset& a) { return a.path == target; });
  return it == all.end() ? nullptr : &*it;
}

}  // namespace vlic::client_web
