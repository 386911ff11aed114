#include "rt_setup.h"

#include <fcntl.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/utsname.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>

#include "os_error.h"

namespace cutbox {
namespace {

// AddressSanitizer reserves terabytes of shadow memory: mlockall() would try to
// populate all of it. Sanitizer builds are for tests, never for control.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif

std::string read_line(const char* path, bool* exists) {
  std::ifstream in(path);
  if (exists != nullptr) {
    *exists = in.good();
  }
  std::string s;
  std::getline(in, s);
  return s;
}

// Touches `bytes` of stack below the caller so those pages are faulted in (and,
// after mlockall(MCL_FUTURE), locked) before the loop needs them. noinline and a
// write after the recursive call: each level really owns its frame (no tail
// call folding the frames into one); the volatile writes cannot be elided.
__attribute__((noinline)) std::uint32_t prefault_stack(std::size_t bytes) {
  constexpr std::size_t kChunk = std::size_t{16} * 1024U;
  volatile std::uint8_t buf[kChunk];  // NOLINT: a raw frame of stack, on purpose
  buf[0] = 0;
  for (std::size_t i = 256U; i < kChunk; i += 256U) {
    buf[i] = 0;
  }
  std::uint32_t deeper = 0;
  if (bytes > kChunk) {
    deeper = prefault_stack(bytes - kChunk);
  }
  return deeper + buf[0];
}

std::string cpu_list(const cpu_set_t& set) {
  std::string s;
  int run_start = -1;
  for (int c = 0; c <= CPU_SETSIZE; ++c) {
    const bool in = c < CPU_SETSIZE && CPU_ISSET(static_cast<std::size_t>(c), &set);
    if (in && run_start < 0) {
      run_start = c;
    } else if (!in && run_start >= 0) {
      if (!s.empty()) {
        s += ",";
      }
      s += std::to_string(run_start);
      if (c - 1 > run_start) {
        s += "-" + std::to_string(c - 1);
      }
      run_start = -1;
    }
  }
  return s;
}

const char* policy_name(int p) {
  switch (p) {
    case SCHED_FIFO:
      return "SCHED_FIFO";
    case SCHED_RR:
      return "SCHED_RR";
    case SCHED_OTHER:
      return "SCHED_OTHER";
    case SCHED_BATCH:
      return "SCHED_BATCH";
    case SCHED_IDLE:
      return "SCHED_IDLE";
    default:
      return "unknown";
  }
}

void warn_line(std::FILE* warn, RtReport* r, const std::string& what, int err, const char* consequence) {
  ++r->warnings;
  if (warn != nullptr) {
    std::fprintf(warn, "cutbox: warning: %s failed: %s; %s\n", what.c_str(), errno_text(err).c_str(), consequence);
  }
}

// A required item failed: an error line, and the report's failures.
void fail_line(std::FILE* warn, RtReport* r, const std::string& what, int err, const char* remedy) {
  r->failures.push_back(what + " failed: " + errno_text(err));
  if (warn != nullptr) {
    std::fprintf(warn, "cutbox: error: %s failed: %s (%s)\n", what.c_str(), errno_text(err).c_str(), remedy);
  }
}

}  // namespace

RtSetup::~RtSetup() {
  if (dma_fd_ >= 0) {
    ::close(dma_fd_);
  }
}

RtReport RtSetup::apply(const RtOptions& opt, std::FILE* warn) {
  RtReport r;
  utsname u{};
  if (::uname(&u) == 0) {
    r.kernel = std::string(u.release) + " " + u.version;
  }
  bool have_rt_file = false;
  const std::string rt = read_line("/sys/kernel/realtime", &have_rt_file);
  r.preempt_rt = have_rt_file && rt == "1";
  r.realtime_note = have_rt_file ? "/sys/kernel/realtime=" + rt : "no /sys/kernel/realtime";
  r.isolated_cpus = read_line("/sys/devices/system/cpu/isolated", nullptr);
  r.nohz_full = read_line("/sys/devices/system/cpu/nohz_full", nullptr);
  if (r.nohz_full == "(null)") {
    r.nohz_full.clear();
  }

  if (opt.lock_memory && kAddressSanitizer) {
    ++r.warnings;
    if (warn != nullptr) {
      std::fprintf(warn,
                   "cutbox: warning: mlockall skipped: AddressSanitizer build (its shadow memory cannot be locked)\n");
    }
  } else if (opt.lock_memory) {
    if (::mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      r.memory_locked = true;
    } else if (opt.required) {
      fail_line(warn, &r, "mlockall(MCL_CURRENT|MCL_FUTURE)", errno, "needs LimitMEMLOCK=infinity or CAP_IPC_LOCK");
    } else {
      warn_line(warn, &r, "mlockall(MCL_CURRENT|MCL_FUTURE)", errno,
                "running with pageable memory (page faults can delay cycles; raise LimitMEMLOCK)");
    }
  }
  (void)prefault_stack(opt.stack_prefault_bytes);

  if (opt.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    if (opt.cpu < CPU_SETSIZE) {
      CPU_SET(static_cast<std::size_t>(opt.cpu), &set);
    }
    if (opt.cpu >= CPU_SETSIZE || ::sched_setaffinity(0, sizeof set, &set) != 0) {
      const int err = opt.cpu >= CPU_SETSIZE ? EINVAL : errno;
      warn_line(warn, &r, "sched_setaffinity(CPU " + std::to_string(opt.cpu) + ")", err,
                "running on the inherited CPU set");
    }
  }

  if (opt.priority > 0) {
    sched_param sp{};
    sp.sched_priority = opt.priority;
    if (::sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
      const std::string what = "sched_setscheduler(SCHED_FIFO, " + std::to_string(opt.priority) + ")";
      if (opt.required) {
        fail_line(warn, &r, what, errno, "needs CAP_SYS_NICE or LimitRTPRIO");
      } else {
        warn_line(warn, &r, what, errno,
                  "running under the default time-sharing scheduler (wake-up latency not bounded; "
                  "needs CAP_SYS_NICE or LimitRTPRIO)");
      }
    }
  } else if (opt.required) {
    r.failures.emplace_back("SCHED_FIFO not requested (priority 0)");
    if (warn != nullptr) {
      std::fprintf(warn, "cutbox: error: SCHED_FIFO not requested (priority 0)\n");
    }
  }

  // 1 ns timer slack: a SCHED_OTHER fallback would otherwise wake up to 50 us
  // late by design (SCHED_FIFO threads get no slack anyway).
  (void)::prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);

  if (opt.hold_dma_latency) {
    dma_fd_ = ::open("/dev/cpu_dma_latency", O_RDWR | O_CLOEXEC);
    if (dma_fd_ >= 0) {
      const std::int32_t zero = 0;
      if (::write(dma_fd_, &zero, sizeof zero) == static_cast<ssize_t>(sizeof zero)) {
        r.dma_latency_held = true;
      } else {
        warn_line(warn, &r, "write 0 to /dev/cpu_dma_latency", errno, "C-states not restricted");
        ::close(dma_fd_);
        dma_fd_ = -1;
      }
    }
    // Not openable (no such device, no rights): reported as "not held", no warning.
  }

  const int pol = ::sched_getscheduler(0);
  r.policy = policy_name(pol);
  sched_param got{};
  if (::sched_getparam(0, &got) == 0) {
    r.priority = got.sched_priority;
  }
  cpu_set_t now;
  CPU_ZERO(&now);
  if (::sched_getaffinity(0, sizeof now, &now) == 0) {
    r.affinity = cpu_list(now);
  }
  return r;
}

std::string RtSetup::describe(const RtReport& r) {
  std::string s = "kernel " + r.kernel + "; PREEMPT_RT " + (r.preempt_rt ? "yes" : "no") + " (" + r.realtime_note +
                  "); scheduling " + r.policy + " priority " + std::to_string(r.priority) + "; CPUs " + r.affinity +
                  "; isolated CPUs " + (r.isolated_cpus.empty() ? "none" : r.isolated_cpus) + "; nohz_full " +
                  (r.nohz_full.empty() ? "none" : r.nohz_full) + "; memory " +
                  (r.memory_locked ? "locked" : "NOT locked") + "; /dev/cpu_dma_latency " +
                  (r.dma_latency_held ? "held at 0" : "not held");
  return s;
}

}  // namespace cutbox
