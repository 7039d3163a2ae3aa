// Small helpers the benchmarks share: medians, percentiles and the machine's CPU name.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace vlic::bench {

inline double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Nearest-rank percentile (p in [0, 100]) of `v`: a value that was measured.
inline double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto rank = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  return v[std::clamp<std::size_t>(rank, 1, v.size()) - 1];
}

// Puts `section` into the Markdown file `file` in place of the section whose heading
// starts with `title` (up to the next "## "), or at its end when there is none.
inline void replace_section(const std::string& file, const std::string& title, const std::string& section) {
  std::string doc;
  {
    std::ifstream in(file, std::ios::binary);
    doc.assign(std::istreambuf_iterator<char>(in), {});
  }
  const std::size_t start = doc.find(title);
  if (start == std::string::npos) {
    doc += "\n" + section;
  } else {
    const std::size_t next = doc.find("\n## ", start + 3);
    doc = doc.substr(0, start) + section + (next == std::string::npos ? "" : doc.substr(next));
  }
  std::ofstream(file, std::ios::binary | std::ios::trunc) << doc;
}

inline std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "unknown CPU";
}

}  // namespace vlic::bench
