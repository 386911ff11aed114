#include <cstddef>

#include "conformance/report.h"

namespace cutbox::conformance {

std::size_t Report::failed() const noexcept {
  std::size_t n = 0;
  for (const Check& c : checks) {
    n += c.pass ? 0U : 1U;
  }
  return n;
}

void print_text(const Report& r, std::FILE* out) {
  for (const Check& c : r.checks) {
    std::fprintf(out, "%s %-9s %s\n", c.pass ? "PASS" : "FAIL", c.name.c_str(), c.detail.c_str());
  }
  std::fprintf(out, "cutbox-conformance: %s node on %s: %s (%zu checks, %zu failed)\n", r.role.c_str(),
               r.ifname.c_str(), r.pass() ? "CONFORMS" : "DOES NOT CONFORM", r.checks.size(), r.failed());
}

}  // namespace cutbox::conformance
