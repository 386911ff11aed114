// cutbox-frames: firmware-encoded frames of every message for seeded random
// values, for checking the DBC against the codec with an independent reader
// (tests/tools/dbc_canmatrix_test.py, python3-canmatrix).
//
// stdout: candump -L lines, "(sec.usec) IFACE ID##<flags><data>" (flags 1 = BRS).
// --json FILE: what was asked of the encoder, one record per line of stdout:
//   {"seed": S, "frames": [
//     {"index": i, "id": 256, "name": "MASTER_CMD", "len": 32, "page": null,
//      "values": {"E2E_CRC": c, "E2E_Counter": k, "Enable": 1, ..., "Fx": null}},
//     ...,
//     {"index": j, "id": 304, "name": "BOX_STATUS", "len": 64, "page": 1,
//      "typed": {"page": 1, "state": 3, ..., "session": 1234567890123, "console_seq": [..]}},
//     ...]}
//
// Two kinds of records:
// - "values": the generic codec (proto::encode) with one physical value per
//   signal. null is NaN (the "not available" raw). E2E_CRC and E2E_Counter are
//   the values the encoder wrote. In a multiplexed message (BOX_STATUS by Page,
//   BOX_TRACE by TareSel) the selector is the frame's page and only the signals
//   of that page (and those of every frame) are listed: the others are not in
//   the frame. The pages cycle through every page of the table plus one page
//   that has no signals, when the selector can carry it (BOX_STATUS page 2:
//   only the common signals). Frames 0, 1, 2 of each message (of each page)
//   carry every signal at its minimum, its maximum, and NaN (or 0 where a
//   signal has no NA); the others a mix of extremes, full-range and small values.
// - "typed": the typed encoders of node_codec.h (what Box, the nodes and the
//   console send) with the view's fields, named as in the view: BOX_STATUS
//   page 0 and page 1, BOX_TRACE for each tare selector, OPERATOR_CMD,
//   MASTER_STATE and SLAVE_STATE; --typed N of each (default 10).
//
// Exit 0; 2 on a usage error; 1 when the sidecar cannot be written.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"

namespace cutbox {
namespace {

constexpr const char* kUsage =
    "usage: cutbox-frames [--seed N] [--per-message N] [--typed N] [--iface NAME] [--json FILE] > frames.log\n";

/// Uniform double in [0, 1) from the raw 64-bit output (portable across
/// standard libraries, unlike std::uniform_real_distribution).
double unit(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11U) * 0x1.0p-53; }

/// Uniform double in [lo, hi).
double uniform(std::mt19937_64& rng, double lo, double hi) { return lo + (hi - lo) * unit(rng); }

/// Uniform integer in [0, n).
std::uint64_t below(std::mt19937_64& rng, std::uint64_t n) { return n == 0 ? 0 : rng() % n; }

enum class Pattern : std::uint8_t { kMin, kMax, kNa, kMix };

double pick(const proto::SignalDef& s, Pattern p, std::mt19937_64& rng) {
  switch (p) {
    case Pattern::kMin:
      return s.min;
    case Pattern::kMax:
      return s.max;
    case Pattern::kNa:
      return s.has_na ? std::nan("") : 0.0;
    case Pattern::kMix:
      break;
  }
  const double span = s.max - s.min;
  switch (rng() % 8U) {
    case 0:
      return s.min;
    case 1:
      return s.max;
    case 2:
      return s.has_na ? std::nan("") : s.min + span * unit(rng);
    case 3:
    case 4:
      return s.min + span * unit(rng);
    default: {
      // Small values around zero (clamped to the range): what devices really send.
      const double mag = std::pow(10.0, -6.0 * unit(rng));
      const double v = (2.0 * unit(rng) - 1.0) * mag;
      return v < s.min ? s.min : (v > s.max ? s.max : v);
    }
  }
}

/// SignalDef::mux as a page number, -1 for a signal of every frame or the selector.
int page_of(std::int8_t mux) { return mux < 0 ? -1 : static_cast<int>(static_cast<unsigned char>(mux)); }

/// The pages a multiplexed message's frames cycle through: every page of the
/// table, then one without signals when the selector can carry it. Empty for
/// a message without a selector.
std::vector<int> pages_of(const proto::MessageDef& def) {
  std::vector<int> pages;
  const std::size_t sel = proto::mux_selector(def);
  if (sel >= def.signal_count) {
    return pages;
  }
  int top = -1;
  for (std::size_t i = 0; i < def.signal_count; ++i) {
    const int p = page_of(def.signals[i].mux);
    if (p >= 0) {
      bool known = false;
      for (const int q : pages) {
        known = known || q == p;
      }
      if (!known) {
        pages.push_back(p);
      }
      top = p > top ? p : top;
    }
  }
  if (static_cast<double>(top + 1) <= def.signals[sel].max) {
    pages.push_back(top + 1);
  }
  return pages;
}

class Json {
 public:
  explicit Json(std::FILE* f) : f_(f) {}
  bool on() const { return f_ != nullptr; }
  void raw(const char* s) {
    if (f_ != nullptr) std::fputs(s, f_);
  }
  void key(const char* k) {
    if (f_ == nullptr) return;
    std::fprintf(f_, "%s\"%s\": ", first_ ? "" : ", ", k);
    first_ = false;
  }
  void open_object() {
    raw("{");
    first_ = true;
  }
  void close_object() {
    raw("}");
    first_ = false;
  }
  void number(double v) {
    if (f_ == nullptr) return;
    if (std::isnan(v)) {
      std::fputs("null", f_);
    } else {
      std::fprintf(f_, "%.17g", v);
    }
  }
  void integer(std::uint64_t v) {
    if (f_ != nullptr) std::fprintf(f_, "%llu", static_cast<unsigned long long>(v));
  }
  void field(const char* k, double v) {
    key(k);
    number(v);
  }
  void field_int(const char* k, std::uint64_t v) {
    key(k);
    integer(v);
  }
  void field_bool(const char* k, bool v) { field_int(k, v ? 1U : 0U); }
  void field_vec(const char* k, const Vec4& v) {
    key(k);
    raw("[");
    for (int i = 0; i < 4; ++i) {
      if (i > 0) raw(", ");
      number(v(i));
    }
    raw("]");
  }

 private:
  std::FILE* f_;
  bool first_ = true;
};

class Writer {
 public:
  Writer(std::string iface, std::FILE* json) : iface_(std::move(iface)), json_(json) {}

  /// Prints the frame's candump line and opens its JSON record (up to the
  /// "values" or "typed" object, which the caller fills and close_record() ends).
  void begin(const proto::CanFrame& f, const proto::MessageDef& def, int page, const char* kind) {
    std::printf("(%010zu.%06zu) %s %03X##%X", 1 + index_ / 1000, (index_ % 1000) * 1000, iface_.c_str(),
                static_cast<unsigned>(f.id), f.brs ? 1U : 0U);
    for (std::size_t b = 0; b < f.len; ++b) {
      std::printf("%02X", static_cast<unsigned>(f.data[b]));
    }
    std::printf("\n");
    if (json_.on()) {
      json_.raw(index_ == 0 ? "" : ",\n");
      json_.open_object();
      json_.field_int("index", index_);
      json_.field_int("id", def.id);
      json_.key("name");
      json_.raw("\"");
      json_.raw(def.name);
      json_.raw("\"");
      json_.field_int("len", def.len);
      json_.key("page");
      if (page >= 0) {
        json_.integer(static_cast<std::uint64_t>(page));
      } else {
        json_.raw("null");
      }
      json_.key(kind);
      json_.open_object();
    }
    ++index_;
  }
  void end() {
    json_.close_object();
    json_.close_object();
  }
  Json& json() { return json_; }

 private:
  std::string iface_;
  Json json_;
  std::size_t index_ = 0;
};

void generic_frames(Writer& w, std::size_t per_message, std::mt19937_64& rng) {
  for (std::size_t mi = 0; mi < proto::kMessageCount; ++mi) {
    const auto m = static_cast<proto::Msg>(mi);
    const proto::MessageDef& def = proto::message(m);
    const std::size_t sel = proto::mux_selector(def);
    const std::vector<int> pages = pages_of(def);
    const std::size_t fixed = 3 * (pages.empty() ? 1 : pages.size());
    const std::size_t count = per_message > fixed ? per_message : fixed;
    for (std::size_t k = 0; k < count; ++k) {
      const Pattern pat = k < fixed ? static_cast<Pattern>(k % 3) : Pattern::kMix;
      int page = -1;
      if (!pages.empty()) {
        page = pages[k < fixed ? k / 3 : below(rng, pages.size())];
      }
      double values[64] = {};
      for (std::size_t s = 2; s < def.signal_count; ++s) {
        values[s] = pick(def.signals[s], pat, rng);
      }
      if (page >= 0) {
        values[sel] = page;
      }
      const auto counter = static_cast<std::uint8_t>(rng() & 0xFFU);
      proto::CanFrame f;
      proto::encode(m, values, counter, &f);
      values[proto::sig::kCrc] = static_cast<double>(f.data[0] | (f.data[1] << 8U));
      values[proto::sig::kCounter] = static_cast<double>(counter);
      w.begin(f, def, page, "values");
      for (std::size_t s = 0; s < def.signal_count; ++s) {
        const int mux = page_of(def.signals[s].mux);
        if (mux >= 0 && mux != page) {
          continue;  // another page's signal: not in this frame
        }
        w.json().field(def.signals[s].name, values[s]);
      }
      w.end();
    }
  }
}

template <typename E>
E any_enum(std::mt19937_64& rng, E last) {
  return static_cast<E>(below(rng, static_cast<std::uint64_t>(last) + 1U));
}

Vec4 any_vec(std::mt19937_64& rng, double lin, double ang) {
  return Vec4(uniform(rng, -lin, lin), uniform(rng, -lin, lin), uniform(rng, -lin, lin), uniform(rng, -ang, ang));
}

void status_frame(Writer& w, std::uint8_t page, std::mt19937_64& rng) {
  proto::StatusView v;
  v.page = page;
  v.state = any_enum(rng, State::kFault);
  v.mode = any_enum(rng, Mode::kC);
  v.phase = any_enum(rng, EngagePhase::kClutchWait);
  v.fault = any_enum(rng, FaultCode::kSlaveAuth);
  v.cycle = static_cast<std::uint32_t>(rng());
  // Every field is set whatever the page: the other page's must not travel.
  v.event = any_enum(rng, Event::kRefusedAuth);
  v.fault_sub = static_cast<std::uint16_t>(rng());
  v.absent_mask = static_cast<std::uint8_t>(below(rng, 4));
  v.limit_flags = static_cast<std::uint16_t>(rng());
  v.fault_cycle = static_cast<std::uint32_t>(rng());
  v.missed_deadlines = static_cast<std::uint32_t>(rng());
  v.master_age_s = static_cast<double>(below(rng, 65536)) * 1e-6;
  v.slave_age_s = static_cast<double>(below(rng, 65536)) * 1e-6;
  v.e2e_bad_total = static_cast<std::uint32_t>(rng());
  v.mode_change_ignored = static_cast<std::uint16_t>(rng());
  v.rx_unknown = static_cast<std::uint16_t>(rng());
  v.tx_failed = static_cast<std::uint16_t>(rng());
  v.master_age_cycles = static_cast<std::uint8_t>(rng());
  v.slave_age_cycles = static_cast<std::uint8_t>(rng());
  v.master_enabled = (rng() & 1U) != 0;
  v.slave_enabled = (rng() & 1U) != 0;
  v.chain_closed = (rng() & 1U) != 0;
  v.master_limited = (rng() & 1U) != 0;
  v.slave_limited = (rng() & 1U) != 0;
  v.foreign_sender = (rng() & 1U) != 0;
  v.master_echo_fresh = (rng() & 1U) != 0;
  v.slave_echo_fresh = (rng() & 1U) != 0;
  v.rx_dropped = static_cast<std::uint16_t>(rng());
  v.foreign_id = static_cast<std::uint16_t>(below(rng, 0x800));
  v.rx_wrong_bus = static_cast<std::uint16_t>(rng());
  v.blocked_by = any_enum(rng, Event::kRefusedAuth);
  for (std::uint16_t& s : v.console_seq) {
    s = static_cast<std::uint16_t>(rng());
  }
  v.console_seq_valid = static_cast<std::uint8_t>(below(rng, 16));
  v.profile = static_cast<std::uint8_t>(rng());
  v.session = rng();
  v.master_key_id = static_cast<std::uint8_t>(rng());
  v.slave_key_id = static_cast<std::uint8_t>(rng());
  v.console_key_id = static_cast<std::uint8_t>(rng());
  v.auth_bad_master = static_cast<std::uint16_t>(rng());
  v.auth_bad_slave = static_cast<std::uint16_t>(rng());
  v.auth_bad_console = static_cast<std::uint16_t>(rng());
  v.not_keyed = static_cast<std::uint16_t>(rng());
  v.tare_bias = any_vec(rng, 30.0, 3.0);
  proto::CanFrame f;
  proto::encode_status(v, static_cast<std::uint8_t>(rng()), &f);
  w.begin(f, proto::message(proto::Msg::kBoxStatus), page, "typed");
  Json& j = w.json();
  j.field_int("page", v.page);
  j.field_int("state", static_cast<std::uint64_t>(v.state));
  j.field_int("mode", static_cast<std::uint64_t>(v.mode));
  j.field_int("phase", static_cast<std::uint64_t>(v.phase));
  j.field_int("fault", static_cast<std::uint64_t>(v.fault));
  j.field_int("cycle", v.cycle);
  if (page == 0) {
    j.field_int("event", static_cast<std::uint64_t>(v.event));
    j.field_int("fault_sub", v.fault_sub);
    j.field_int("absent_mask", v.absent_mask);
    j.field_int("limit_flags", v.limit_flags);
    j.field_int("fault_cycle", v.fault_cycle);
    j.field_int("missed_deadlines", v.missed_deadlines);
    j.field("master_age_s", v.master_age_s);
    j.field("slave_age_s", v.slave_age_s);
    j.field_int("e2e_bad_total", v.e2e_bad_total);
    j.field_int("mode_change_ignored", v.mode_change_ignored);
    j.field_int("rx_unknown", v.rx_unknown);
    j.field_int("tx_failed", v.tx_failed);
    j.field_int("master_age_cycles", v.master_age_cycles);
    j.field_int("slave_age_cycles", v.slave_age_cycles);
    j.field_bool("master_enabled", v.master_enabled);
    j.field_bool("slave_enabled", v.slave_enabled);
    j.field_bool("chain_closed", v.chain_closed);
    j.field_bool("master_limited", v.master_limited);
    j.field_bool("slave_limited", v.slave_limited);
    j.field_bool("foreign_sender", v.foreign_sender);
    j.field_bool("master_echo_fresh", v.master_echo_fresh);
    j.field_bool("slave_echo_fresh", v.slave_echo_fresh);
    j.field_int("rx_dropped", v.rx_dropped);
    j.field_int("foreign_id", v.foreign_id);
    j.field_int("rx_wrong_bus", v.rx_wrong_bus);
    j.field_int("blocked_by", static_cast<std::uint64_t>(v.blocked_by));
  } else {
    j.key("console_seq");
    j.raw("[");
    for (std::size_t i = 0; i < v.console_seq.size(); ++i) {
      j.raw(i == 0 ? "" : ", ");
      j.integer(v.console_seq[i]);
    }
    j.raw("]");
    j.field_int("console_seq_valid", v.console_seq_valid);
    j.field_int("profile", v.profile);
    j.field_int("session", v.session);
    j.field_int("master_key_id", v.master_key_id);
    j.field_int("slave_key_id", v.slave_key_id);
    j.field_int("console_key_id", v.console_key_id);
    j.field_int("auth_bad_master", v.auth_bad_master);
    j.field_int("auth_bad_slave", v.auth_bad_slave);
    j.field_int("auth_bad_console", v.auth_bad_console);
    j.field_int("not_keyed", v.not_keyed);
    j.field_vec("tare_bias", v.tare_bias);
  }
  w.end();
}

void trace_frame(Writer& w, std::uint8_t sel, std::mt19937_64& rng) {
  proto::TraceView v;
  v.cycle = static_cast<std::uint32_t>(rng());
  v.trace.p_sd = any_vec(rng, 0.3, 3.0);
  v.trace.tau_c = any_vec(rng, 40.0, 4.0);  // tau_c(2) is set but not carried
  v.trace.d_tot = uniform(rng, 0.0, 0.5);
  v.trace.pivot = uniform(rng, -3.0, 3.0);
  v.ramp = static_cast<double>(below(rng, 256)) * 0.004;
  v.master_cmd = any_vec(rng, 40.0, 4.0);
  v.tare_sel = sel;
  v.tare_bias = any_vec(rng, 30.0, 3.0);
  proto::CanFrame f;
  proto::encode_trace(v, static_cast<std::uint8_t>(rng()), &f);
  w.begin(f, proto::message(proto::Msg::kBoxTrace), sel, "typed");
  Json& j = w.json();
  j.field_int("cycle", v.cycle);
  j.field_vec("p_sd", v.trace.p_sd);
  j.field_vec("tau_c", v.trace.tau_c);
  j.field("d_tot", v.trace.d_tot);
  j.field("pivot", v.trace.pivot);
  j.field("ramp", v.ramp);
  j.field_vec("master_cmd", v.master_cmd);
  j.field_int("tare_sel", v.tare_sel);
  j.field_vec("tare_bias", v.tare_bias);
  w.end();
}

void operator_frame(Writer& w, std::mt19937_64& rng) {
  proto::OperatorView v;
  v.request = any_enum(rng, RequestKind::kProfile);
  v.mode = any_enum(rng, Mode::kC);
  v.console = static_cast<std::uint8_t>(below(rng, kConsoleCount));
  v.arg = static_cast<std::uint8_t>(rng());
  v.seq = static_cast<std::uint16_t>(rng());
  v.session = rng();
  proto::CanFrame f;
  proto::encode_operator(v, static_cast<std::uint8_t>(rng()), &f);
  w.begin(f, proto::message(proto::Msg::kOperatorCmd), -1, "typed");
  Json& j = w.json();
  j.field_int("request", static_cast<std::uint64_t>(v.request));
  j.field_int("mode", static_cast<std::uint64_t>(v.mode));
  j.field_int("console", v.console);
  j.field_int("arg", v.arg);
  j.field_int("seq", v.seq);
  j.field_int("session", v.session);
  w.end();
}

void state_frame(Writer& w, proto::Msg m, std::mt19937_64& rng) {
  const bool slave = m == proto::Msg::kSlaveState;
  proto::StateView v;
  DeviceState& d = v.state;
  d.deadman = (rng() & 1U) != 0;
  d.node_fault = (rng() & 1U) != 0;
  d.buttons = static_cast<std::uint8_t>(rng());
  d.node_fault_code = static_cast<std::uint8_t>(rng());
  d.pose = any_vec(rng, 0.5, 3.1);
  // The slave's int24 velocities reach +-8.388607 m/s and +-16.777214 rad/s.
  d.vel = slave ? any_vec(rng, 8.0, 16.0) : any_vec(rng, 50.0, 50.0);
  d.wrench = slave ? any_vec(rng, 100.0, 10.0) : Vec4::Zero();
  d.chain_closed = slave ? (rng() & 1U) != 0 : true;
  v.enabled = (rng() & 1U) != 0;
  v.limited = (rng() & 1U) != 0;
  v.echo_cycle = static_cast<std::uint32_t>(rng());
  proto::CanFrame f;
  proto::encode_state(m, v, static_cast<std::uint8_t>(rng()), &f);
  w.begin(f, proto::message(m), -1, "typed");
  Json& j = w.json();
  j.field_bool("deadman", d.deadman);
  j.field_bool("node_fault", d.node_fault);
  j.field_bool("enabled", v.enabled);
  j.field_bool("limited", v.limited);
  j.field_int("buttons", d.buttons);
  j.field_int("node_fault_code", d.node_fault_code);
  j.field_int("echo_cycle", v.echo_cycle);
  j.field_vec("pose", d.pose);
  j.field_vec("vel", d.vel);
  if (slave) {
    j.field_vec("wrench", d.wrench);
    j.field_bool("chain_closed", d.chain_closed);
  }
  w.end();
}

void typed_frames(Writer& w, std::size_t n, std::mt19937_64& rng) {
  for (std::uint8_t page = 0; page < 2; ++page) {
    for (std::size_t k = 0; k < n; ++k) status_frame(w, page, rng);
  }
  for (std::uint8_t sel = 0; sel < 4; ++sel) {
    for (std::size_t k = 0; k < n; ++k) trace_frame(w, sel, rng);
  }
  for (std::size_t k = 0; k < n; ++k) operator_frame(w, rng);
  for (const proto::Msg m : {proto::Msg::kMasterState, proto::Msg::kSlaveState}) {
    for (std::size_t k = 0; k < n; ++k) state_frame(w, m, rng);
  }
}

int run(int argc, char** argv) {
  unsigned long long seed = 1;
  unsigned long per_message = 50;
  unsigned long typed = 10;
  std::string iface = "vcan0";
  const char* json_path = nullptr;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--help" || a == "-h") {
      std::printf("%s", kUsage);
      return 0;
    }
    if (a == "--seed" && has_value) {
      seed = std::strtoull(argv[++i], nullptr, 10);
    } else if (a == "--per-message" && has_value) {
      per_message = std::strtoul(argv[++i], nullptr, 10);
      if (per_message < 3 || per_message > 100000) {
        std::fprintf(stderr, "cutbox-frames: --per-message must be in [3, 100000]\n%s", kUsage);
        return 2;
      }
    } else if (a == "--typed" && has_value) {
      typed = std::strtoul(argv[++i], nullptr, 10);
      if (typed > 100000) {
        std::fprintf(stderr, "cutbox-frames: --typed must be in [0, 100000]\n%s", kUsage);
        return 2;
      }
    } else if (a == "--iface" && has_value) {
      iface = argv[++i];
    } else if (a == "--json" && has_value) {
      json_path = argv[++i];
    } else {
      std::fprintf(stderr, "cutbox-frames: unknown argument '%s'\n%s", a.c_str(), kUsage);
      return 2;
    }
  }

  std::FILE* json = nullptr;
  if (json_path != nullptr) {
    json = std::fopen(json_path, "w");
    if (json == nullptr) {
      std::fprintf(stderr, "cutbox-frames: cannot write %s\n", json_path);
      return 1;
    }
    std::fprintf(json, "{\"seed\": %llu, \"frames\": [\n", seed);
  }

  std::mt19937_64 rng(seed);
  Writer w(iface, json);
  generic_frames(w, per_message, rng);
  typed_frames(w, typed, rng);
  if (json != nullptr) {
    std::fprintf(json, "\n]}\n");
    if (std::fclose(json) != 0) {
      std::fprintf(stderr, "cutbox-frames: cannot write %s\n", json_path);
      return 1;
    }
  }
  return std::fflush(stdout) == 0 ? 0 : 1;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) { return cutbox::run(argc, argv); }
