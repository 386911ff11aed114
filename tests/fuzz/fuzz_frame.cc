// Fuzz target: the frame decoder and its E2E check, for every message of the
// protocol table, on arbitrary id / length / flags / payload.
//
// Input: byte 0 flags, then the payload (64 bytes at most are used).
//   bits 0-2  message 0..6 of the table (its id), 7: a raw 11-bit id from the next 2 bytes
//   bit 3     the harness writes the correct E2E CRC (so the fuzzer gets past it)
//   bit 4     length = the message's length; else the next byte is the length (mod 65)
//   bit 5     classic CAN frame (fd = false)
// Invariants (abort on violation):
//   - message_index() finds exactly the table entry with that id, or none;
//   - check_integrity() equals an independent reference (exact length, FD,
//     bitwise CRC-16/CCITT-FALSE over bytes 2..len-1 then the data ID);
//   - every signal of an intact frame decodes to NaN only where the signal has
//     a "not available" raw value and carries it, else to a finite value in
//     the signal's [min, max];
//   - encode(decode(f)) is intact and decodes to the same values bit for bit;
//   - the typed decoders (node_codec.h) agree with check_integrity() and their
//     views survive encode -> decode unchanged;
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

void check_signals(std::size_t mi, const CanFrame& f) {
  const proto::MessageDef& def = proto::messages()[mi];
  std::array<double, 32> v{};
  FUZZ_CHECK(def.signal_count <= v.size(), "signal count %u", def.signal_count);
  proto::decode(static_cast<Msg>(mi), f, v.data());
  for (std::size_t i = 0; i < def.signal_count; ++i) {
    const proto::SignalDef& s = def.signals[i];
    const std::uint64_t raw = proto::get_raw(f.data.data(), s);
    if (std::isnan(v[i])) {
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
  std::array<double, 32> w{};
  proto::decode(static_cast<Msg>(mi), g, w.data());
  for (std::size_t i = 2; i < def.signal_count; ++i) {
    FUZZ_CHECK(same_bits(v[i], w[i]), "%s.%s round trip %.17g -> %.17g", def.name, def.signals[i].name, v[i], w[i]);
    FUZZ_CHECK(proto::get_raw(f.data.data(), def.signals[i]) == proto::get_raw(g.data.data(), def.signals[i]),
               "%s.%s raw bits changed in the round trip", def.name, def.signals[i].name);
  }
}

bool same_vec(const Vec4& a, const Vec4& b) {
  for (int i = 0; i < 4; ++i) {
    if (!same_bits(a(i), b(i))) return false;
  }
  return true;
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
      CanFrame g;
      proto::encode_state(m, s, f.data[2], &g);
      proto::StateView s2;
      FUZZ_CHECK(proto::decode_state(g, m, &s2) == Integrity::kOk, "re-encoded state");
      const DeviceState& a = s.state;
      const DeviceState& b = s2.state;
      FUZZ_CHECK(a.deadman == b.deadman && a.node_fault == b.node_fault && a.buttons == b.buttons &&
                     a.node_fault_code == b.node_fault_code && s.enabled == s2.enabled &&
                     s.echo_cycle == s2.echo_cycle && same_vec(a.pose, b.pose) && same_vec(a.vel, b.vel) &&
                     same_vec(a.wrench, b.wrench),
                 "state round trip");
    }
  }
  proto::OperatorView o;
  const Integrity io = proto::decode_operator(f, &o);
  const bool op_ok =
      f.id == proto::kIdOperatorCmd && proto::check_integrity(proto::message(Msg::kOperatorCmd), f) == Integrity::kOk;
  FUZZ_CHECK((io == Integrity::kOk) == op_ok, "decode_operator verdict");
  if (io == Integrity::kOk) {
    FUZZ_CHECK(static_cast<unsigned>(o.request) <= 3U && static_cast<unsigned>(o.mode) <= 3U, "operator enums");
  }
  proto::StatusView st;
  const Integrity is = proto::decode_status(f, &st);
  const bool st_ok =
      f.id == proto::kIdBoxStatus && proto::check_integrity(proto::message(Msg::kBoxStatus), f) == Integrity::kOk;
  FUZZ_CHECK((is == Integrity::kOk) == st_ok, "decode_status verdict");
  if (is == Integrity::kOk) {
    FUZZ_CHECK(static_cast<unsigned>(st.state) <= 4U && static_cast<unsigned>(st.mode) <= 3U &&
                   static_cast<unsigned>(st.phase) <= 2U,
               "status enums");
  }
  proto::TraceView tv;
  const Integrity it = proto::decode_trace(f, &tv);
  const bool tr_ok =
      f.id == proto::kIdBoxTrace && proto::check_integrity(proto::message(Msg::kBoxTrace), f) == Integrity::kOk;
  FUZZ_CHECK((it == Integrity::kOk) == tr_ok, "decode_trace verdict");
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
  const std::size_t sel = flags & 7U;
  const proto::MessageDef* def = nullptr;
  if (sel < proto::kMessageCount) {
    def = &proto::messages()[sel];
    f.id = def->id;
  } else {
    f.id = r.u16() & 0x7FFU;
  }
  if ((flags & 0x10U) != 0 && def != nullptr) {
    f.len = def->len;
  } else {
    f.len = static_cast<std::uint8_t>(r.u8() % 65U);
  }
  f.fd = (flags & 0x20U) == 0;
  f.brs = f.fd;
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
  if ((flags & 0x08U) != 0 && def != nullptr && f.len >= 3) {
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
