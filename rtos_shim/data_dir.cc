#include "data_dir.h"

#include <climits>
#include <cstdlib>
#include <string>

#include <unistd.h>

namespace cutbox::paths {

namespace {

std::string parent_of(const std::string& path) {
  const std::string::size_type slash = path.find_last_of('/');
  if (slash == std::string::npos) {
    return ".";
  }
  return slash == 0 ? std::string("/") : path.substr(0, slash);
}

}  // namespace

std::string data_dir() {
  if (const char* env = std::getenv("CUTBOX_DATA_DIR"); env != nullptr && env[0] != '\0') {
    std::string d = env;
    while (d.size() > 1 && d.back() == '/') {
      d.pop_back();
    }
    return d;
  }
  char buf[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);  // the kernel resolves every link
  if (n <= 0) {
    return {};
  }
  const std::string exe(buf, static_cast<std::size_t>(n));
  const std::string prefix = parent_of(parent_of(exe));
  return (prefix == "/" ? std::string() : prefix) + "/share/cutbox";
}

std::string data_file(const std::string& relative) { return data_dir() + "/" + relative; }

}  // namespace cutbox::paths
