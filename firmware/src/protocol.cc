#include "cutbox/protocol.h"

#include "cutbox/core_io.h"

#include <cmath>
#include <cstring>
#include <limits>

#include "frame_fields.h"
#include "frame_tables.h"

namespace cutbox::proto {
namespace {

using namespace tables;  // NOLINT(google-build-using-namespace): the tables are this file's subject

template <std::size_t N>
constexpr std::uint8_t count_of(const SignalDef (&)[N]) {
  return static_cast<std::uint8_t>(N);
}

constexpr std::array<MessageDef, kMessageCount> kMessages{{
    {"MASTER_CMD", kIdMasterCmd, 32, 0xCB00, "BOX", "MASTER", kCmdSignals, count_of(kCmdSignals),
     "box to master, every cycle: wrench to render and enable"},
    {"SLAVE_CMD", kIdSlaveCmd, 32, 0xCB01, "BOX", "SLAVE", kCmdSignals, count_of(kCmdSignals),
     "box to slave, every cycle: wrench to apply or HOLD"},
    {"MASTER_STATE", kIdMasterState, 64, 0xCB02, "MASTER", "BOX", kMasterStateSignals, count_of(kMasterStateSignals),
     "master to box, answering each MASTER_CMD"},
    {"SLAVE_STATE", kIdSlaveState, 64, 0xCB03, "SLAVE", "BOX", kSlaveStateSignals, count_of(kSlaveStateSignals),
     "slave to box, answering each SLAVE_CMD"},
    {"OPERATOR_CMD", kIdOperatorCmd, 24, 0xCB04, "CONSOLE", "BOX", kOperatorSignals, count_of(kOperatorSignals),
     "operator request, sent on demand on the console bus"},
    {"BOX_STATUS", kIdBoxStatus, 64, 0xCB05, "BOX", "MASTER,SLAVE,CONSOLE", kStatusSignals, count_of(kStatusSignals),
     "box status, 100 Hz, on the master, slave and console buses"},
    {"BOX_TRACE", kIdBoxTrace, 64, 0xCB06, "BOX", "CONSOLE", kTraceSignals, count_of(kTraceSignals),
     "law internals, on parameter, outside the control budget"},
    {"KEY_HELLO_MASTER", kIdKeyHelloMaster, 24, 0xCB07, "MASTER", "BOX", kKeyHelloSignals, count_of(kKeyHelloSignals),
     "key handshake: the master link asks for a session key"},
    {"KEY_HELLO_SLAVE", kIdKeyHelloSlave, 24, 0xCB08, "SLAVE", "BOX", kKeyHelloSignals, count_of(kKeyHelloSignals),
     "key handshake: the slave link asks for a session key"},
    {"KEY_HELLO_CONSOLE", kIdKeyHelloConsole, 24, 0xCB09, "CONSOLE", "BOX", kKeyHelloSignals,
     count_of(kKeyHelloSignals), "key handshake: a console asks for a session key"},
    {"KEY_SESSION", kIdKeySession, 32, 0xCB0A, "BOX", "MASTER,SLAVE,CONSOLE", kKeySessionSignals,
     count_of(kKeySessionSignals), "key handshake: the box's answer, in BOOT, IDLE and FAULT"},
}};

static_assert(count_of(kCmdSignals) == sig::cmd::kCount);
static_assert(count_of(kMasterStateSignals) == sig::state::kMasterCount);
static_assert(count_of(kSlaveStateSignals) == sig::state::kSlaveCount);
static_assert(count_of(kOperatorSignals) == sig::op::kCount);
static_assert(count_of(kStatusSignals) == sig::status::kCount);
static_assert(count_of(kTraceSignals) == sig::trace::kCount);
static_assert(count_of(kKeyHelloSignals) == sig::key::kHelloCount);
static_assert(count_of(kKeySessionSignals) == sig::key::kSessionCount);

constexpr ValueName kStateValues[] = {{0, "BOOT"}, {1, "IDLE"}, {2, "ENGAGE"}, {3, "ACTIVE"}, {4, "FAULT"}};
constexpr ValueName kModeValues[] = {{0, "NONE"}, {1, "T"}, {2, "U"}, {3, "C"}};
constexpr ValueName kPhaseValues[] = {{0, "NONE"}, {1, "ALIGN"},  {2, "RAMP"},
                                      {3, "ACK"},  {4, "CLUTCH"}, {5, "CLUTCH_WAIT"}};
constexpr ValueName kRequestValues[] = {{0, "NONE"},  {1, "ENGAGE"}, {2, "DISENGAGE"},
                                        {3, "RESET"}, {4, "TARE"},   {5, "PROFILE"}};
constexpr ValueName kFaultValues[] = {
    {0, "NONE"},
    {1, "PARAM_INVALID"},
    {2, "MASTER_TIMEOUT"},
    {3, "SLAVE_TIMEOUT"},
    {4, "MASTER_E2E"},
    {5, "SLAVE_E2E"},
    {6, "MASTER_NODE_FAULT"},
    {7, "SLAVE_NODE_FAULT"},
    {8, "BUS_ERROR"},
    {9, "EXT_FORCE"},
    {10, "OVERSPEED"},
    {11, "WORKSPACE"},
    {12, "TRACKING"},
    {13, "OUTPUT_LIMIT"},
    {14, "NON_FINITE"},
    {15, "LOOP_OVERRUN"},
    {16, "MASTER_DISABLED"},
    {17, "SLAVE_DISABLED"},
    {18, "FOREIGN_SENDER"},
    {19, "MASTER_AUTH"},
    {20, "SLAVE_AUTH"},
};
constexpr ValueName kEventValues[] = {
    {0, "NONE"},
    {1, "ENGAGE_ACCEPTED"},
    {2, "REFUSED_MASTER_ABSENT"},
    {3, "REFUSED_SLAVE_ABSENT"},
    {4, "REFUSED_MASTER_NODE_FAULT"},
    {5, "REFUSED_SLAVE_NODE_FAULT"},
    {6, "REFUSED_DEADMAN"},
    {7, "REFUSED_NO_MODE"},
    {8, "REFUSED_PARAMS"},
    {9, "REFUSED_WORKSPACE"},
    {10, "REFUSED_EXT_FORCE"},
    {11, "REFUSED_MASTER_MOVING"},
    {12, "REFUSED_SLAVE_MOVING"},
    {13, "REFUSED_NOT_IDLE"},
    {14, "ALIGN_TIMEOUT"},
    {15, "DEADMAN_RELEASED"},
    {16, "DISENGAGED"},
    {17, "RESET_ACCEPTED"},
    {18, "RESET_REFUSED_CAUSE"},
    {19, "RESET_REFUSED_DEADMAN"},
    {20, "REFUSED_FAULT"},
    {21, "REFUSED_BUS_ERROR"},
    {22, "REFUSED_SESSION"},
    {23, "REFUSED_SEQ"},
    {24, "REFUSED_MASTER_NO_ECHO"},
    {25, "REFUSED_SLAVE_NO_ECHO"},
    {26, "REFUSED_MASTER_ENABLED"},
    {27, "REFUSED_SLAVE_ENABLED"},
    {28, "REFUSED_CHAIN_OPEN"},
    {29, "ENABLING_CHAIN_OPEN"},
    {30, "REFUSED_FOREIGN_SENDER"},
    {31, "REFUSED_UNSUPPORTED"},
    {32, "REFUSED_AUTH"},
    {33, "REFUSED_CLUTCH_HELD"},
    {34, "TARE_STARTED"},
    {35, "TARE_DONE"},
    {36, "REFUSED_TARE_MOVING"},
    {37, "REFUSED_TARE_FORCE"},
    {38, "REFUSED_TARE_CONTACT"},
    {39, "TARE_ABORTED"},
    {40, "TARE_STALE"},
    {41, "TARE_EXPIRED"},
    {42, "REFUSED_NO_TARE"},
    {43, "PROFILE_SELECTED"},
    {44, "REFUSED_NO_PROFILE"},
};

template <std::size_t N>
constexpr std::uint8_t values_of(const ValueName (&)[N]) {
  return static_cast<std::uint8_t>(N);
}
static_assert(values_of(kEventValues) == static_cast<std::uint8_t>(kEventLast) + 1U, "an Event without a name");

constexpr ValueTable kValueTables[] = {
    {"State", kStateValues, values_of(kStateValues)},     {"Mode", kModeValues, values_of(kModeValues)},
    {"Phase", kPhaseValues, values_of(kPhaseValues)},     {"Request", kRequestValues, values_of(kRequestValues)},
    {"FaultCode", kFaultValues, values_of(kFaultValues)}, {"Event", kEventValues, values_of(kEventValues)},
};

std::uint64_t mask_of(std::uint8_t length) noexcept {
  return length >= 64 ? ~std::uint64_t{0} : ((std::uint64_t{1} << length) - 1U);
}

}  // namespace

namespace detail {
constexpr std::array<MessageDef, kMessageCount> kMessageTable = kMessages;
}  // namespace detail

std::size_t message_index(std::uint32_t id) noexcept {
  for (std::size_t i = 0; i < kMessageCount; ++i) {
    if (kMessages[i].id == id) {
      return i;
    }
  }
  return kMessageCount;
}

const ValueTable* value_tables(std::size_t* count) noexcept {
  *count = sizeof(kValueTables) / sizeof(kValueTables[0]);
  return kValueTables;
}

namespace {

// CRC-16/CCITT-FALSE (poly 0x1021, MSB first), slice-by-8: kCrcTables[0][v] is
// the bitwise CRC of byte value v, kCrcTables[k][v] the same byte followed by
// k zero bytes, so eight bytes cost eight lookups (computed at compile time).
using CrcTables = std::array<std::array<std::uint16_t, 256>, 8>;
constexpr CrcTables make_crc_tables() noexcept {
  CrcTables t{};
  for (unsigned v = 0; v < 256U; ++v) {
    unsigned crc = v << 8U;
    for (int b = 0; b < 8; ++b) {
      crc = (crc & 0x8000U) != 0 ? ((crc << 1U) ^ 0x1021U) : (crc << 1U);
    }
    t[0][v] = static_cast<std::uint16_t>(crc & 0xFFFFU);
  }
  for (std::size_t k = 1; k < t.size(); ++k) {
    for (unsigned v = 0; v < 256U; ++v) {
      const unsigned prev = t[k - 1][v];
      t[k][v] = static_cast<std::uint16_t>(((prev << 8U) ^ t[0][prev >> 8U]) & 0xFFFFU);
    }
  }
  return t;
}
constexpr CrcTables kCrcTables = make_crc_tables();
static_assert(kCrcTables[0][1] == 0x1021U && kCrcTables[0][0x80] == 0x9188U, "CRC-16/CCITT-FALSE table");

}  // namespace

namespace {

/// Eight bytes through the register `c`: eight lookups.
CUTBOX_ALWAYS_INLINE unsigned crc_slice8(unsigned c, unsigned b0, unsigned b1, unsigned b2, unsigned b3, unsigned b4,
                                         unsigned b5, unsigned b6, unsigned b7) noexcept {
  const auto& t = kCrcTables;
  // The register's two bytes fold into the first two data bytes.
  return static_cast<unsigned>(t[7][(b0 ^ (c >> 8U)) & 0xFFU]) ^ t[6][(b1 ^ c) & 0xFFU] ^ t[5][b2] ^ t[4][b3] ^
         t[3][b4] ^ t[2][b5] ^ t[1][b6] ^ t[0][b7];
}

/// Whole slices of 8 bytes; returns the register, `data` and `len` past them.
CUTBOX_ALWAYS_INLINE unsigned crc_slices(unsigned c, const std::uint8_t*& data, std::size_t& len) noexcept {
  for (; len >= 8U; len -= 8U, data += 8U) {
    c = crc_slice8(c, data[0], data[1], data[2], data[3], data[4], data[5], data[6], data[7]);
  }
  return c;
}

CUTBOX_ALWAYS_INLINE unsigned crc_bytes(unsigned c, const std::uint8_t* data, std::size_t len) noexcept {
  for (std::size_t i = 0; i < len; ++i) {
    c = ((c << 8U) ^ kCrcTables[0][((c >> 8U) ^ data[i]) & 0xFFU]) & 0xFFFFU;
  }
  return c;
}

}  // namespace

std::uint16_t crc16_ccitt_false(const std::uint8_t* data, std::size_t len, std::uint16_t crc) noexcept {
  const unsigned c = crc_slices(crc, data, len);
  return static_cast<std::uint16_t>(crc_bytes(c, data, len));
}

std::uint16_t e2e_crc(const MessageDef& m, const std::uint8_t* data) noexcept {
  // Bytes 2..len-1, then the data ID (low byte first). Every length of the
  // table is a multiple of 8: its last 6 payload bytes and the ID make the
  // last slice.
  const auto id_lo = static_cast<unsigned>(m.data_id & 0xFFU);
  const auto id_hi = static_cast<unsigned>(m.data_id >> 8U);
  const std::uint8_t* p = data + 2;
  std::size_t n = static_cast<std::size_t>(m.len) - 2U;
  unsigned c = crc_slices(0xFFFFU, p, n);
  if (n == 6U) {
    c = crc_slice8(c, p[0], p[1], p[2], p[3], p[4], p[5], id_lo, id_hi);
  } else {
    const std::uint8_t id[2] = {static_cast<std::uint8_t>(id_lo), static_cast<std::uint8_t>(id_hi)};
    c = crc_bytes(crc_bytes(c, p, n), id, 2);
  }
  return static_cast<std::uint16_t>(c);
}

// Little-endian (Intel) signals, a byte at a time: the bits of the signal that
// fall into one byte are masked in or out together. A step takes 1..8 bits.
void put_raw(std::uint8_t* data, const SignalDef& s, std::uint64_t raw) noexcept {
  raw &= mask_of(s.length);
  std::uint32_t bit = s.start_bit;
  std::uint32_t left = s.length;
  while (left > 0) {
    const std::uint32_t off = bit & 7U;
    const std::uint32_t room = 8U - off;
    // 1..8 bits this step; "& 15" states the bound for the static analyzer.
    const std::uint32_t take = (left < room ? left : room) & 15U;
    const auto mask = static_cast<std::uint8_t>(static_cast<unsigned>(mask_of(static_cast<std::uint8_t>(take))) << off);
    const auto bits = static_cast<std::uint8_t>((static_cast<unsigned>(raw & 0xFFU) << off) & mask);
    std::uint8_t& byte = data[bit / 8U];
    byte = static_cast<std::uint8_t>((byte & static_cast<std::uint8_t>(~mask)) | bits);
    raw >>= take;
    bit += take;
    left -= take;
  }
}

std::uint64_t get_raw(const std::uint8_t* data, const SignalDef& s) noexcept {
  std::uint64_t raw = 0;
  std::uint32_t bit = s.start_bit;
  std::uint32_t left = s.length;
  std::uint32_t shift = 0;
  while (left > 0) {
    const std::uint32_t off = bit & 7U;
    const std::uint32_t room = 8U - off;
    const std::uint32_t take = (left < room ? left : room) & 15U;  // 1..8 bits, as in put_raw
    const auto chunk = (static_cast<unsigned>(data[bit / 8U]) >> off) &
                       static_cast<unsigned>(mask_of(static_cast<std::uint8_t>(take)));
    raw |= static_cast<std::uint64_t>(chunk) << (shift & 63U);  // shift < length <= 64
    shift += take;
    bit += take;
    left -= take;
  }
  return raw;
}

std::uint64_t to_raw(const SignalDef& s, double physical) noexcept {
  if (s.length == 0 || s.length > 64) {
    return 0;  // no such signal in the table (a test checks every length)
  }
  return fields::raw_of(s, physical);
}

double to_physical(const SignalDef& s, std::uint64_t raw) noexcept {
  if (s.length == 0 || s.length > 64) {
    return std::numeric_limits<double>::quiet_NaN();  // no such signal in the table (a test checks it)
  }
  return fields::physical_of(s, raw);
}

std::size_t mux_selector(const MessageDef& m) noexcept {
  for (std::size_t i = 0; i < m.signal_count; ++i) {
    if (m.signals[i].mux == kMuxSelector) {
      return i;
    }
  }
  return m.signal_count;
}

std::uint8_t* start_frame(const MessageDef& def, CanFrame* out) noexcept {
  out->id = def.id;
  out->len = def.len;
  out->fd = true;
  out->brs = true;
  out->data.fill(0);
  return out->data.data();
}

void encode(Msg m, const double* values, std::uint8_t counter, CanFrame* out) noexcept {
  const MessageDef& def = message(m);
  start_frame(def, out);
  const std::size_t sel = mux_selector(def);
  const auto page = static_cast<std::int64_t>(sel < def.signal_count ? to_raw(def.signals[sel], values[sel]) : 0U);
  for (std::size_t i = 2; i < def.signal_count; ++i) {
    const SignalDef& s = def.signals[i];
    if (s.mux >= 0 && s.mux != page) {
      continue;  // another page's signal
    }
    put_raw(out->data.data(), s, to_raw(s, values[i]));
  }
  out->data[2] = counter;
  write_e2e_crc(def, out);
}

void decode(Msg m, const CanFrame& f, double* values) noexcept {
  const MessageDef& def = message(m);
  const std::size_t sel = mux_selector(def);
  const auto page = static_cast<std::int64_t>(sel < def.signal_count ? get_raw(f.data.data(), def.signals[sel]) : 0U);
  for (std::size_t i = 0; i < def.signal_count; ++i) {
    const SignalDef& s = def.signals[i];
    values[i] = (s.mux >= 0 && s.mux != page) ? std::numeric_limits<double>::quiet_NaN()
                                              : to_physical(s, get_raw(f.data.data(), s));
  }
}

void write_e2e_crc(const MessageDef& m, CanFrame* f) noexcept {
  const std::uint16_t crc = e2e_crc(m, f->data.data());
  f->data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
  f->data[1] = static_cast<std::uint8_t>(crc >> 8U);
}

Integrity check_integrity(const MessageDef& m, const CanFrame& f) noexcept {
  if (f.len != m.len || !f.fd) {
    return Integrity::kBadLength;
  }
  const std::uint16_t got = static_cast<std::uint16_t>(f.data[0] | (f.data[1] << 8U));
  return got == e2e_crc(m, f.data.data()) ? Integrity::kOk : Integrity::kBadCrc;
}

}  // namespace cutbox::proto
