#include "tools/console_requests.h"

#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

namespace cutbox::tools::console {
namespace {

/// a - b in 16-bit serial arithmetic.
std::int32_t serial16(std::uint16_t a, std::uint16_t b) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>(a - b));
}

}  // namespace

bool parse_hex64(const std::string& s, std::uint64_t* out) {
  std::size_t i = (s.size() > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) ? 2 : 0;
  if (s.size() <= i || s.size() - i > 16) {
    return false;
  }
  std::uint64_t v = 0;
  for (; i < s.size(); ++i) {
    const char c = s[i];
    std::uint64_t d = 0;
    if (c >= '0' && c <= '9') {
      d = static_cast<std::uint64_t>(c - '0');
    } else if (c >= 'a' && c <= 'f') {
      d = static_cast<std::uint64_t>(c - 'a') + 10U;
    } else if (c >= 'A' && c <= 'F') {
      d = static_cast<std::uint64_t>(c - 'A') + 10U;
    } else {
      return false;
    }
    v = (v << 4U) | d;
  }
  *out = v;
  return true;
}

ConsoleState read_state(const std::string& path, const std::string& ifname, unsigned console,
                        std::vector<std::string>* others) {
  ConsoleState st;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string name;
    unsigned c = 0;
    unsigned seq = 0;
    unsigned counter = 0;
    std::string session;
    std::uint64_t s = 0;
    if (!(ls >> name >> c >> seq >> counter >> session) || seq > 65535U || counter > 255U ||
        !parse_hex64(session, &s)) {
      continue;  // not a line of this format (the one-line v1 "seq counter" file): dropped
    }
    if (name == ifname && c == console) {
      st.have = true;
      st.seq = static_cast<std::uint16_t>(seq);
      st.counter = static_cast<std::uint8_t>(counter);
      st.session = s;
    } else {
      others->push_back(line);
    }
  }
  return st;
}

bool write_state(const std::string& path, const std::string& ifname, unsigned console, const ConsoleState& st,
                 const std::vector<std::string>& others) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    for (const std::string& l : others) {
      out << l << '\n';
    }
    char buf[160];
    std::snprintf(buf, sizeof buf, "%s %u %u %u %016" PRIx64 "\n", ifname.c_str(), console,
                  static_cast<unsigned>(st.seq), static_cast<unsigned>(st.counter), st.session);
    out << buf;
    out.flush();
    if (!out) {
      return false;
    }
  }
  return std::rename(tmp.c_str(), path.c_str()) == 0;
}

void remember_session(const Options& opt, std::uint64_t session) {
  std::vector<std::string> others;
  ConsoleState file = read_state(opt.state_file, opt.ifname, opt.console, &others);
  if (file.have && file.session != session) {
    file.session = session;
    (void)write_state(opt.state_file, opt.ifname, opt.console, file, others);
  }
}

Choice next_seq(const Options& opt, const ConsoleState& file, const Seen& seen, std::uint64_t clock_us) {
  Choice c;
  if (opt.force_seq) {
    c.seq = opt.seq;
    c.why = "forced by --seq";
    return c;
  }
  const bool box_valid = seen.page1 && (seen.v.console_seq_valid & (1U << opt.console)) != 0;
  const std::uint16_t box = box_valid ? seen.v.console_seq[opt.console] : 0;
  std::uint16_t base = 0;
  if (file.have && box_valid) {
    const std::int32_t lead = serial16(file.seq, box);
    if (lead > static_cast<std::int32_t>(kMaxFileLead)) {
      base = box;
      c.why = "the box consumed " + std::to_string(box) + "; the state file's " + std::to_string(file.seq) +
              " is ahead by requests the box never consumed";
    } else if (lead >= 0) {
      base = file.seq;
      c.why = "state file " + std::to_string(file.seq) + ", box consumed " + std::to_string(box);
    } else {
      base = box;
      c.why = "box consumed " + std::to_string(box) + ", state file " + std::to_string(file.seq);
    }
  } else if (box_valid) {
    base = box;
    c.why = "box consumed " + std::to_string(box) + ", no state file entry";
  } else if (file.have) {
    base = file.seq;
    c.why = std::string("state file ") + std::to_string(file.seq) +
            (seen.page1 ? ", nothing consumed from this console since the box's boot" : "");
  } else {
    base = static_cast<std::uint16_t>((clock_us / 1000U) % 65536U);
    c.why = "from the clock (no state file entry, nothing consumed from this console)";
  }
  c.seq = static_cast<std::uint16_t>(base + 1U);
  return c;
}

bool send_request(const Options& opt, const Seen& seen, bool console_key, LinkEnd& sealer, SocketCanPort& port,
                  Clock& clock, Sent* out) {
  std::vector<std::string> others;
  ConsoleState file = read_state(opt.state_file, opt.ifname, opt.console, &others);
  const std::uint64_t t = clock.now_us();
  const Choice ch = next_seq(opt, file, seen, t);
  proto::OperatorView ov;
  ov.request = opt.cmd == Command::kEngage      ? RequestKind::kEngage
               : opt.cmd == Command::kDisengage ? RequestKind::kDisengage
               : opt.cmd == Command::kTare      ? RequestKind::kTare
               : opt.cmd == Command::kProfile   ? RequestKind::kProfile
                                                : RequestKind::kReset;
  ov.mode = opt.mode;
  ov.arg = opt.cmd == Command::kProfile ? opt.profile : 0;
  ov.console = opt.console;
  ov.seq = ch.seq;
  ov.session = opt.force_session ? opt.session : (seen.page1 ? seen.v.session : file.session);
  std::uint8_t c =
      file.have ? static_cast<std::uint8_t>(file.counter + 1U) : static_cast<std::uint8_t>((t / 7U) % 256U);
  // The state first: a request that reached the box is never repeated with this Seq by the next run.
  ConsoleState next = file;
  next.have = true;
  next.seq = ov.seq;
  next.counter = static_cast<std::uint8_t>(c + 2U);
  if (seen.page1) {
    next.session = seen.v.session;
  }
  if (!write_state(opt.state_file, opt.ifname, opt.console, next, others)) {
    std::fprintf(stderr, "cutbox-console: warning: cannot write %s: the next run takes its Seq from the box only\n",
                 opt.state_file.c_str());
  }
  // Sealed under the key of the Session the request carries (a DISENGAGE
  // without a console key goes unsealed: the box honours it anyway).
  if (console_key) {
    sealer.use_session(ov.session);
  }
  int frames = 0;
  for (int k = 0; k < 3; ++k) {
    proto::CanFrame f;
    proto::encode_operator(ov, c, &f);
    sealer.seal(proto::Msg::kOperatorCmd, auth::operator_freshness(ov.console, ov.seq), &f);
    if (port.send(f)) {
      ++frames;
    }
    c = static_cast<std::uint8_t>(c + 1U);
    if (k < 2) {
      clock.sleep_until_us(clock.now_us() + 2000U);
    }
  }
  out->at_us = clock.now_us();
  out->seq = ov.seq;
  if (frames == 0) {
    std::fprintf(stderr, "cutbox-console: %s: every send failed (%s)\n", opt.ifname.c_str(),
                 port.stats().last_tx_errno != 0 ? std::strerror(port.stats().last_tx_errno) : "queue full");
    return false;
  }
  if (!opt.json) {
    const bool known_session = opt.force_session || seen.page1 || file.session != 0;
    char session[40] = "unknown (0)";
    if (known_session) {
      std::snprintf(session, sizeof session, "0x%016" PRIx64, ov.session);
    }
    std::printf("cutbox-console: sent %s%s%s Seq %u (%s) console %u session %s%s (%d frames%s) on %s\n",
                value_name("Request", static_cast<int>(ov.request)), opt.mode != Mode::kNone ? " mode " : "",
                opt.mode != Mode::kNone ? value_name("Mode", static_cast<int>(opt.mode)) : "",
                static_cast<unsigned>(ov.seq), ch.why.c_str(), static_cast<unsigned>(opt.console), session,
                opt.force_session ? " (forced)" : "", frames, console_key ? ", sealed" : ", unsealed: no console key",
                opt.ifname.c_str());
    std::fflush(stdout);
  }
  return true;
}

}  // namespace cutbox::tools::console
