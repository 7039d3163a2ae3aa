#include "vlic/renderer/malloc_pages.h"

#include <unistd.h>

#include <cstdlib>
#include <string>

namespace vlic::renderer {

void restart_with_huge_page_malloc(char** argv) {
  constexpr const char* kTunable = "glibc.malloc.hugetlb=1";
  if (const char* off = std::getenv("VLIC_MALLOC_AS_IS"); off && *off) return;
  const char* cur = std::getenv("GLIBC_TUNABLES");
  const bool had = cur != nullptr;
  const std::string now = had ? cur : "";                              // a copy: setenv may invalidate cur
  if (now.find("glibc.malloc.hugetlb=") != std::string::npos) return;  // set (or chosen) already
  const std::string next = now.empty() ? kTunable : now + ":" + kTunable;
  if (::setenv("GLIBC_TUNABLES", next.c_str(), 1) != 0) return;
  ::setenv("VLIC_MALLOC_AS_IS", "1", 1);  // never a second restart, whatever glibc makes of it
  ::execv("/proc/self/exe", argv);
  // execv returned: carry on as we are, with the environment as it was.
  if (had) {
    ::setenv("GLIBC_TUNABLES", now.c_str(), 1);
  } else {
    ::unsetenv("GLIBC_TUNABLES");
  }
  ::unsetenv("VLIC_MALLOC_AS_IS");
}

}  // namespace vlic::renderer
