// Fuzz target: the frame decoder and its E2E check, for every message of the
// protocol table, on arbitrary id / length / flags / payload.
//
// Input: byte 0 flags, then the payload (64 bytes at most are used).
//   bits 0-3  message 0..10 of the table (its id); 11..15: a raw 11-bit id
//             from the next 2 bytes
//   bit 4     the harness writes the correct E2E CRC (so the fuzzer gets past it)
//   bit 5     length = the message's length; else the next byte is the length (mod 65)
//   bit 6     classic CAN frame (fd = false)
//   bit 7     a multiplexed message's page selector is set to the next byte
//             (its low bits) before the CRC, so every page is easy to reach
// Invariants (abort on violation):
//   - message_index() finds exactly the table entry with that id, or none;
//   - check_integrity() equals an independent reference (exact length, FD,
//     bitwise CRC-16/CCITT-FALSE over bytes 2..len-1 then the data ID);
//   - every signal of an intact frame decodes to NaN only where the signal has
//     a "not available" raw value and carries it, or belongs to another page
//     than the frame's (multiplexed messages: BOX_STATUS, BOX_TRACE), else to a
//     finite value in the signal's [min, max];
//   - encode(decode(f)) is intact and decodes to the same values bit for bit,
//     with the same raw bits in every signal of the frame's page;
//   - the typed decoders (node_codec.h) agree with check_integrity(), give
//     enumerations in range, and their views survive encode -> decode
//     unchanged (both status pages, each trace tare selector, the operator's
//     console / Seq / Session, the states' Limited and ChainClosed); a status
//     frame of one page leaves the other page's fields of the view alone;
//   - the receiver's counter check matches a reference model.
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"
#include "fuzz_support.h"

namespace cutbox {
namespace {

using proto::CanFrame;
using proto::Integrity;
using proto::Msg;

// Independent reference of the E2E CRC (bit by bit, reflected nowhere).
std::uint16_t ref_crc(const std::uint8_t* data, std::size_t len, std::uint16_t data_id) {
  std::uint32_t crc = 0xFFFF;
  auto feed = [&crc](std::uint8_t byte) {
    for (int b = 7; b >= 0; --b) {
      const std::uint32_t in = (static_cast<std::uint32_t>(byte) >> static_cast<unsigned>(b)) & 1U;
      const std::uint32_t top = (crc >> 15U) & 1U;
      crc = (crc << 1U) & 0xFFFFU;
      if ((in ^ top) != 0U) crc ^= 0x1021U;
    }
  };
  for (std::size_t i = 2; i < len; ++i) feed(data[i]);
  feed(static_cast<std::uint8_t>(data_id & 0xFFU));
  feed(static_cast<std::uint8_t>(data_id >> 8U));
  return static_cast<std::uint16_t>(crc);
}

bool same_bits(double a, double b) {
  std::uint64_t x = 0;
  std::uint64_t y = 0;
  std::memcpy(&x, &a, sizeof x);
  std::memcpy(&y, &b, sizeof y);
  return x == y || (std::isnan(a) && std::isnan(b));
}

/// The page of a frame of a multiplexed message (-1: not multiplexed).
int page_of(const proto::MessageDef& def, const CanFrame& f) {
  const std::size_t sel = proto::mux_selector(def);
  return sel < def.signal_count ? static_cast<int>(proto::get_raw(f.data.data(), def.signals[sel])) : -1;
}

bool in_frame(const proto::SignalDef& s, int page) { return s.mux < 0 || s.mux == page; }

void check_signals(std::size_t mi, const CanFrame& f) {
  const proto::MessageDef& def = proto::messages()[mi];
  std::array<double, 64> v{};
  FUZZ_CHECK(def.signal_count <= v.size(), "signal count %u", def.signal_count);
  proto::decode(static_cast<Msg>(mi), f, v.data());
  const int page = page_of(def, f);
  for (std::size_t i = 0; i < def.signal_count; ++i) {
    const proto::SignalDef& s = def.signals[i];
    const std::uint64_t raw = proto::get_raw(f.data.data(), s);
    if (!in_frame(s, page)) {
      FUZZ_CHECK(std::isnan(v[i]), "%s.%s (page %d) decoded from a page-%d frame", def.name, s.name, s.mux, page);
    } else if (std::isnan(v[i])) {
      const bool na = s.has_na && s.is_signed && raw == (std::uint64_t{1} << (s.length - 1U));
      FUZZ_CHECK(na, "%s.%s NaN without the NA raw value (raw %llu)", def.name, s.name,
                 static_cast<unsigned long long>(raw));
    } else {
      const double tol = 1e-9 * std::max(1.0, std::abs(s.max));
      FUZZ_CHECK(std::isfinite(v[i]) && v[i] >= s.min - tol && v[i] <= s.max + tol, "%s.%s = %.17g outside [%g, %g]",
                 def.name, s.name, v[i], s.min, s.max);
    }
  }
  // Round trip through the encoder with the frame's own counter.
  CanFrame g;
  proto::encode(static_cast<Msg>(mi), v.data(), f.data[2], &g);
  FUZZ_CHECK(g.id == def.id && g.len == def.len && g.fd, "encoded header of %s", def.name);
  FUZZ_CHECK(proto::check_integrity(def, g) == Integrity::kOk, "re-encoded %s not intact", def.name);
  FUZZ_CHECK(page_of(def, g) == page, "%s page %d re-encoded as %d", def.name, page, page_of(def, g));
  std::array<double, 64> w{};
  proto::decode(static_cast<Msg>(mi), g, w.data());
  for (std::size_t i = 2; i < def.signal_count; ++i) {
    FUZZ_CHECK(same_bits(v[i], w[i]), "%s.%s round trip %.17g -> %.17g", def.name, def.signals[i].name, v[i], w[i]);
    if (in_frame(def.signals[i], page)) {
      FUZZ_CHECK(proto::get_raw(f.data.data(), def.signals[i]) == proto::get_raw(g.data.data(), def.signals[i]),
                 "%s.%s raw bits changed in the round trip", def.name, def.signals[i].name);
    }
  }
}

bool same_vec(const Vec4& a, const Vec4& b) {
  for (int i = 0; i < 4; ++i) {
    if (!same_bits(a(i), b(i))) return false;
  }
  return true;
}

bool same_status(const proto::StatusView& a, const proto::StatusView& b) {
  if (a.page != b.page || a.state != b.state || a.mode != b.mode || a.phase != b.phase || a.fault != b.fault ||
      a.cycle != b.cycle) {
    return false;
  }
  if (a.page == 0) {
    return a.event == b.event && a.fault_sub == b.fault_sub && a.absent_mask == b.absent_mask &&
           a.limit_flags == b.limit_flags && a.fault_cycle == b.fault_cycle &&
           a.missed_deadlines == b.missed_deadlines && same_bits(a.master_age_s, b.master_age_s) &&
           same_bits(a.slave_age_s, b.slave_age_s) && a.e2e_bad_total == b.e2e_bad_total &&
           same_bits(a.wake_latency_max_s, b.wake_latency_max_s) &&
           same_bits(a.wake_latency_avg_s, b.wake_latency_avg_s) && same_bits(a.compute_max_s, b.compute_max_s) &&
           a.mode_change_ignored == b.mode_change_ignored && a.rx_unknown == b.rx_unknown &&
           a.tx_failed == b.tx_failed && a.master_age_cycles == b.master_age_cycles &&
           a.slave_age_cycles == b.slave_age_cycles && a.master_enabled == b.master_enabled &&
           a.slave_enabled == b.slave_enabled && a.chain_closed == b.chain_closed &&
           a.master_limited == b.master_limited && a.slave_limited == b.slave_limited &&
           a.foreign_sender == b.foreign_sender && a.master_echo_fresh == b.master_echo_fresh &&
           a.slave_echo_fresh == b.slave_echo_fresh && a.rx_dropped == b.rx_dropped && a.foreign_id == b.foreign_id &&
           a.rx_wrong_bus == b.rx_wrong_bus && a.blocked_by == b.blocked_by;
  }
  if (a.page == 1) {
    return a.console_seq == b.console_seq && a.console_seq_valid == b.console_seq_valid && a.profile == b.profile &&
           a.session == b.session && a.master_key_id == b.master_key_id && a.slave_key_id == b.slave_key_id &&
           a.console_key_id == b.console_key_id && a.auth_bad_master == b.auth_bad_master &&
           a.auth_bad_slave == b.auth_bad_slave && a.auth_bad_console == b.auth_bad_console &&
           a.not_keyed == b.not_keyed && same_vec(a.tare_bias, b.tare_bias);
  }
  return true;  // a page without signals: the common fields only
}

void check_typed(const CanFrame& f) {
  for (Msg m : {Msg::kMasterCmd, Msg::kSlaveCmd}) {
    proto::CommandView c;
    const Integrity i = proto::decode_command(f, m, &c);
    const bool expect_ok =
        f.id == proto::message(m).id && proto::check_integrity(proto::message(m), f) == Integrity::kOk;
    FUZZ_CHECK((i == Integrity::kOk) == expect_ok, "decode_command verdict");
    if (i == Integrity::kOk) {
      FUZZ_CHECK(static_cast<unsigned>(c.box_state) <= static_cast<unsigned>(State::kFault), "box_state range");
      CanFrame g;
      proto::encode_command(m, c, f.data[2], &g);
      proto::CommandView c2;
      FUZZ_CHECK(proto::decode_command(g, m, &c2) == Integrity::kOk, "re-encoded command");
      FUZZ_CHECK(
          c2.enable == c.enable && c2.box_state == c.box_state && c2.cycle == c.cycle && same_vec(c2.wrench, c.wrench),
          "command round trip");
    }
  }
  for (Msg m : {Msg::kMasterState, Msg::kSlaveState}) {
    proto::StateView s;
    const Integrity i = proto::decode_state(f, m, &s);
    const bool expect_ok =
        f.id == proto::message(m).id && proto::check_integrity(proto::message(m), f) == Integrity::kOk;
    FUZZ_CHECK((i == Integrity::kOk) == expect_ok, "decode_state verdict");
    if (i == Integrity::kOk) {
      if (m == Msg::kMasterState) {
        FUZZ_CHECK(s.state.chain_closed, "the master has no enabling chain bit: decodes closed");
      }
      CanFrame g;
      proto::encode_state(m, s, f.data[2], &g);
      proto::StateView s2;
      FUZZ_CHECK(proto::decode_state(g, m, &s2) == Integrity::kOk, "re-encoded state");
      const DeviceState& a = s.state;
      const DeviceState& b = s2.state;
      FUZZ_CHECK(a.deadman == b.deadman && a.node_fault == b.node_fault && a.buttons == b.buttons &&
                     a.node_fault_code == b.node_fault_code && a.chain_closed == b.chain_closed &&
                     s.enabled == s2.enabled && s.limited == s2.limited && s.echo_cycle == s2.echo_cycle &&
                     same_vec(a.pose, b.pose) && same_vec(a.vel, b.vel) && same_vec(a.wrench, b.wrench),
                 "state round trip");
    }
  }
  proto::OperatorView o;
  const Integrity io = proto::decode_operator(f, &o);
  const bool op_ok =
      f.id == proto::kIdOperatorCmd && proto::check_integrity(proto::message(Msg::kOperatorCmd), f) == Integrity::kOk;
  FUZZ_CHECK((io == Integrity::kOk) == op_ok, "decode_operator verdict");
  if (io == Integrity::kOk) {
    FUZZ_CHECK(static_cast<unsigned>(o.request) <= static_cast<unsigned>(RequestKind::kProfile) &&
                   static_cast<unsigned>(o.mode) <= 3U && o.console < kConsoleCount,
               "operator enums / console");
    CanFrame g;
    proto::encode_operator(o, f.data[2], &g);
    proto::OperatorView o2;
    FUZZ_CHECK(proto::decode_operator(g, &o2) == Integrity::kOk, "re-encoded operator");
    FUZZ_CHECK(o2.request == o.request && o2.mode == o.mode && o2.console == o.console && o2.arg == o.arg &&
                   o2.seq == o.seq && o2.session == o.session,
               "operator round trip");
  }
  proto::StatusView st;
  const Integrity is = proto::decode_status(f, &st);
  const bool st_ok =
      f.id == proto::kIdBoxStatus && proto::check_integrity(proto::message(Msg::kBoxStatus), f) == Integrity::kOk;
  FUZZ_CHECK((is == Integrity::kOk) == st_ok, "decode_status verdict");
  if (is == Integrity::kOk) {
    FUZZ_CHECK(static_cast<unsigned>(st.state) <= static_cast<unsigned>(State::kFault) &&
                   static_cast<unsigned>(st.mode) <= static_cast<unsigned>(Mode::kC) &&
                   static_cast<unsigned>(st.phase) <= static_cast<unsigned>(EngagePhase::kClutchWait) &&
                   static_cast<unsigned>(st.fault) <= static_cast<unsigned>(FaultCode::kSlaveAuth) &&
                   static_cast<unsigned>(st.event) <= static_cast<unsigned>(kEventLast) &&
                   static_cast<unsigned>(st.blocked_by) <= static_cast<unsigned>(kEventLast) && st.page <= 15U,
               "status enums");
    CanFrame g;
    proto::encode_status(st, f.data[2], &g);
    proto::StatusView st2;
    FUZZ_CHECK(proto::decode_status(g, &st2) == Integrity::kOk, "re-encoded status");
    FUZZ_CHECK(same_status(st, st2), "status page %u round trip", st.page);
    // A frame of one page leaves the other page's fields of the view alone.
    constexpr std::uint64_t kMark = 0x0123456789ABCDEFULL;
    proto::StatusView keep;
    keep.event = Event::kRefusedAuth;
    keep.session = kMark;
    FUZZ_CHECK(proto::decode_status(f, &keep) == Integrity::kOk, "status decoded twice");
    FUZZ_CHECK(st.page == 0 || keep.event == Event::kRefusedAuth, "page %u frame wrote the page-0 Event", st.page);
    FUZZ_CHECK(st.page == 1 || keep.session == kMark, "page %u frame wrote the Session", st.page);
  }
  proto::TraceView tv;
  const Integrity it = proto::decode_trace(f, &tv);
  const bool tr_ok =
      f.id == proto::kIdBoxTrace && proto::check_integrity(proto::message(Msg::kBoxTrace), f) == Integrity::kOk;
  FUZZ_CHECK((it == Integrity::kOk) == tr_ok, "decode_trace verdict");
  if (it == Integrity::kOk) {
    FUZZ_CHECK(tv.tare_sel <= 3U && tv.trace.tau_c(2) == 0.0, "trace tare selector %u / tau_c z", tv.tare_sel);
    for (int c = 0; c < 4; ++c) {
      FUZZ_CHECK(c == tv.tare_sel || tv.tare_bias(c) == 0.0, "trace filled tare component %d of selector %u", c,
                 tv.tare_sel);
    }
    CanFrame g;
    proto::encode_trace(tv, f.data[2], &g);
    proto::TraceView tv2;
    FUZZ_CHECK(proto::decode_trace(g, &tv2) == Integrity::kOk, "re-encoded trace");
    FUZZ_CHECK(tv2.cycle == tv.cycle && tv2.tare_sel == tv.tare_sel && same_vec(tv2.trace.p_sd, tv.trace.p_sd) &&
                   same_vec(tv2.trace.tau_c, tv.trace.tau_c) && same_bits(tv2.trace.d_tot, tv.trace.d_tot) &&
                   same_bits(tv2.trace.pivot, tv.trace.pivot) && same_bits(tv2.ramp, tv.ramp) &&
                   same_vec(tv2.master_cmd, tv.master_cmd) && same_vec(tv2.tare_bias, tv.tare_bias),
               "trace round trip");
  }
}

// The receiver's counter check against its definition (protocol.h): first
// frame valid; delta 0 stale; 1..max valid; else bad, resynchronised.
void check_counters(fuzz::Reader& r) {
  const auto max_step = static_cast<std::uint8_t>(1U + (r.u8() % 8U));
  proto::CounterCheck cc;
  bool seen = false;
  std::uint8_t last = 0;
  for (int k = 0; k < 16 && !r.empty(); ++k) {
    const std::uint8_t c = r.u8();
    const E2eVerdict v = cc.check(c, max_step);
    E2eVerdict want = E2eVerdict::kValid;
    if (seen) {
      const auto d = static_cast<std::uint8_t>(c - last);
      want = d == 0 ? E2eVerdict::kStale : (d <= max_step ? E2eVerdict::kValid : E2eVerdict::kBadCounter);
    }
    FUZZ_CHECK(v == want, "counter check %u after %u (max %u): %u, want %u", c, last, max_step,
               static_cast<unsigned>(v), static_cast<unsigned>(want));
    if (!seen || want != E2eVerdict::kStale) last = c;
    seen = true;
  }
}

}  // namespace
}  // namespace cutbox

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace cutbox;  // NOLINT(google-build-using-namespace)
  fuzz::Reader r(data, size);
  const std::uint8_t flags = r.u8();
  proto::CanFrame f;
  const std::size_t sel = flags & 15U;
  const proto::MessageDef* def = nullptr;
  if (sel < proto::kMessageCount) {
    def = &proto::messages()[sel];
    f.id = def->id;
  } else {
    f.id = r.u16() & 0x7FFU;
  }
  if ((flags & 0x20U) != 0 && def != nullptr) {
    f.len = def->len;
  } else {
    f.len = static_cast<std::uint8_t>(r.u8() % 65U);
  }
  f.fd = (flags & 0x40U) == 0;
  f.brs = f.fd;
  const std::uint8_t page = (flags & 0x80U) != 0 ? r.u8() : 0;
  r.bytes(f.data.data(), f.len);
  const std::size_t mi = proto::message_index(f.id);
  if (mi < proto::kMessageCount) {
    FUZZ_CHECK(proto::messages()[mi].id == f.id, "message_index(0x%x) -> %zu", f.id, mi);
    def = &proto::messages()[mi];
  } else {
    for (const proto::MessageDef& m : proto::messages()) {
      FUZZ_CHECK(m.id != f.id, "message_index missed 0x%x", f.id);
    }
  }
  if ((flags & 0x80U) != 0 && def != nullptr) {
    const std::size_t ps = proto::mux_selector(*def);
    if (ps < def->signal_count && def->signals[ps].start_bit + def->signals[ps].length <= 8U * f.len) {
      proto::put_raw(f.data.data(), def->signals[ps], page);
    }
  }
  if ((flags & 0x10U) != 0 && def != nullptr && f.len >= 3) {
    const std::uint16_t crc = ref_crc(f.data.data(), f.len, def->data_id);
    f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
    f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
  }
  // Every message's integrity check on this frame, against the reference.
  for (std::size_t m = 0; m < proto::kMessageCount; ++m) {
    const proto::MessageDef& md = proto::messages()[m];
    const Integrity got = proto::check_integrity(md, f);
    Integrity want = Integrity::kBadLength;
    if (f.len == md.len && f.fd) {
      const auto stored = static_cast<std::uint16_t>(f.data[0] | (f.data[1] << 8U));
      want = stored == ref_crc(f.data.data(), f.len, md.data_id) ? Integrity::kOk : Integrity::kBadCrc;
    }
    FUZZ_CHECK(got == want, "check_integrity(%s) = %u, reference %u", md.name, static_cast<unsigned>(got),
               static_cast<unsigned>(want));
    if (got == Integrity::kOk) {
      check_signals(m, f);
    }
  }
  check_typed(f);
  check_counters(r);
  return 0;
}
