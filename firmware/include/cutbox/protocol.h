// The CAN FD protocol of cutbox: messages, signals, E2E protection.
//
// One table (kMessages) describes every frame and signal: the codec encodes
// and decodes through it, and config/cutbox.dbc is printed from it
// (cutbox-dbc; a test checks the committed DBC is exactly that output and
// decodes firmware frames with an independent DBC reader, python3-canmatrix).
//
// Bus: CAN FD, 11-bit IDs, bit-rate switch (1 Mbit/s arbitration, 5 Mbit/s
// data by default). All signals little-endian (Intel, "@1" in the DBC).
//
// E2E (AUTOSAR profile 5 style) on every frame:
//   bytes 0-1  CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected,
//              xorout 0; check 0x29B1 over "123456789"), little-endian, computed
//              over bytes 2..len-1 of the frame followed by the message's
//              16-bit data ID, low byte first;
//   byte 2     alive counter, +1 (mod 256) per frame sent of that message.
// A receiver judges a frame: wrong length -> bad; CRC mismatch -> bad; counter
// equal to the last accepted -> stale (not new, not bad); advanced by 1 ..
// max_counter_step -> valid; advanced further -> bad (then resynchronised).
//
// Synchronisation: box-triggered. Each cycle the box sends MASTER_CMD and
// SLAVE_CMD carrying its cycle counter: that is the SYNC. A device node answers
// every command frame with one state frame sampled when the command arrived,
// echoing the cycle counter; so the box reads in cycle k the states sampled at
// the command of cycle k-1, and reports the age of what it used (arrival time
// and echoed cycle) on BOX_STATUS. A node that gets no valid command for its
// own watchdog time goes safe (master zero force, slave HOLD) and keeps
// reporting its state at its nominal rate so the box sees it in IDLE.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace cutbox::proto {

/// A CAN (FD) frame as the box sees it. `iface` is the box's bus index
/// (0: master bus, 1: slave bus, 2: trace); `timestamp_us` the receive time on
/// the caller's monotonic clock (0: unknown, the box uses now).
struct CanFrame {
  std::uint32_t id = 0;
  std::uint8_t len = 0;
  bool fd = true;
  bool brs = true;
  std::uint8_t iface = 0;
  std::uint64_t timestamp_us = 0;
  std::array<std::uint8_t, 64> data{};
};

/// Message IDs (11-bit). Lower is higher priority: commands, then states.
enum MessageId : std::uint32_t {
  kIdMasterCmd = 0x100,
  kIdSlaveCmd = 0x101,
  kIdMasterState = 0x110,
  kIdSlaveState = 0x111,
  kIdOperatorCmd = 0x120,
  kIdBoxStatus = 0x130,
  kIdBoxTrace = 0x140,
  // v2: the per-link key handshake (DESIGN.md "Security profile"), low rate,
  // outside ENGAGE/ACTIVE. One KEY_HELLO ID per link so that two links never
  // contend with the same ID on a shared bus.
  kIdKeyHelloMaster = 0x150,
  kIdKeyHelloSlave = 0x151,
  kIdKeyHelloConsole = 0x152,
  kIdKeySession = 0x158,
};

/// Index of each message in kMessages.
enum class Msg : std::uint8_t {
  kMasterCmd = 0,
  kSlaveCmd = 1,
  kMasterState = 2,
  kSlaveState = 3,
  kOperatorCmd = 4,
  kBoxStatus = 5,
  kBoxTrace = 6,
  kKeyHelloMaster = 7,
  kKeyHelloSlave = 8,
  kKeyHelloConsole = 9,
  kKeySession = 10,
};
inline constexpr std::size_t kMessageCount = 11;

/// SignalDef::mux: a signal present in every frame of its message, the
/// multiplexor (page selector) itself, or a page number (DBC "m<n>").
inline constexpr std::int8_t kMuxAlways = -1;
inline constexpr std::int8_t kMuxSelector = -2;

struct SignalDef {
  const char* name;
  std::uint16_t start_bit;  ///< Intel (little-endian) start bit
  std::uint8_t length;      ///< bits
  bool is_signed;
  double scale;  ///< physical = raw * scale + offset
  double offset;
  double min;  ///< physical range (DBC), for documentation and saturation
  double max;
  const char* unit;
  bool has_na;              ///< the raw value `na_raw` means "not available" (decodes to NaN)
  const char* value_table;  ///< name of a value table (VAL_) or nullptr
  const char* comment;
  /// kMuxAlways, kMuxSelector (the page signal, DBC "M") or the page this
  /// signal belongs to (DBC "m<page>"): BOX_STATUS and BOX_TRACE are multiplexed.
  std::int8_t mux = kMuxAlways;
};

struct MessageDef {
  const char* name;
  std::uint32_t id;
  std::uint8_t len;       ///< exact payload length (a valid CAN FD DLC length)
  std::uint16_t data_id;  ///< E2E data ID
  const char* sender;     ///< DBC node
  const char* receivers;
  const SignalDef* signals;
  std::uint8_t signal_count;
  const char* comment;
};

/// Raw value reserved for "not available" in signed 32-bit signals.
inline constexpr std::int32_t kNaRawI32 = INT32_MIN;

// ----------------------------------------------------------------- signals
// Indices into each message's signal list (the order of the tables in protocol.cc).
namespace sig {
// common E2E header, every message
inline constexpr std::size_t kCrc = 0;
inline constexpr std::size_t kCounter = 1;
// MASTER_CMD / SLAVE_CMD
namespace cmd {
inline constexpr std::size_t kEnable = 2, kBoxState = 3, kCycle = 4, kFx = 5, kFy = 6, kFz = 7, kMz = 8, kMacLo = 9,
                             kMacHi = 10;
inline constexpr std::size_t kCount = 11;
}  // namespace cmd
// MASTER_STATE / SLAVE_STATE (the slave's velocities are int24, at other bits)
namespace state {
inline constexpr std::size_t kDeadman = 2, kNodeFault = 3, kEnabled = 4, kLimited = 5, kButtons = 6, kNodeFaultCode = 7,
                             kEchoCycle = 8, kPx = 9, kPy = 10, kPz = 11, kPa = 12, kVx = 13, kVy = 14, kVz = 15,
                             kVa = 16, kMacLo = 17, kMacHi = 18;
inline constexpr std::size_t kMasterCount = 19;
inline constexpr std::size_t kFx = 19, kFy = 20, kFz = 21, kMz = 22, kChainClosed = 23;
inline constexpr std::size_t kSlaveCount = 24;
}  // namespace state
namespace op {
inline constexpr std::size_t kRequest = 2, kMode = 3, kConsole = 4, kArg = 5, kSeq = 6, kSessionLo = 7, kSessionHi = 8,
                             kMacLo = 9, kMacHi = 10;
inline constexpr std::size_t kCount = 11;
}  // namespace op
// BOX_STATUS: two pages (kPage); page 0 every frame but every 10th, page 1 the 10th.
namespace status {
// in both pages
inline constexpr std::size_t kState = 2, kMode = 3, kPhase = 4, kPage = 5, kFaultCode = 6, kCycle = 7, kMacLo = 8,
                             kMacHi = 9;
// page 0
inline constexpr std::size_t kEvent = 10, kFaultSub = 11, kAbsent = 12, kLimitFlags = 13, kFaultCycle = 14,
                             kMissed = 15, kMasterAge = 16, kSlaveAge = 17, kE2eBad = 18, kWakeMax = 19, kWakeAvg = 20,
                             kComputeMax = 21, kModeIgnored = 22, kRxUnknown = 23, kTxFailed = 24,
                             kMasterAgeCycles = 25, kSlaveAgeCycles = 26, kMasterEnabled = 27, kSlaveEnabled = 28,
                             kChainClosed = 29, kMasterLimited = 30, kSlaveLimited = 31, kForeign = 32,
                             kMasterFresh = 33, kSlaveFresh = 34, kRxDropped = 35, kForeignId = 36, kRxWrongBus = 37,
                             kBlockedBy = 38;
// page 1
inline constexpr std::size_t kSeq0 = 39, kSeq1 = 40, kSeq2 = 41, kSeq3 = 42, kSeqValid = 43, kProfile = 44,
                             kSessionLo = 45, kSessionHi = 46, kMasterKeyId = 47, kSlaveKeyId = 48, kConsoleKeyId = 49,
                             kAuthBadMaster = 50, kAuthBadSlave = 51, kAuthBadConsole = 52, kNotKeyed = 53,
                             kTareFx = 54, kTareFy = 55, kTareFz = 56, kTareMz = 57;
inline constexpr std::size_t kCount = 58;
}  // namespace status
// BOX_TRACE: the tare bias rides in one multiplexed slot, a component per frame (kTareSel = cycle % 4).
namespace trace {
inline constexpr std::size_t kCycle = 2, kPx = 3, kPy = 4, kPz = 5, kPa = 6, kTcx = 7, kTcy = 8, kTareSel = 9,
                             kTca = 10, kDtot = 11, kPivot = 12, kRamp = 13, kFmx = 14, kFmy = 15, kFmz = 16, kMmz = 17,
                             kTareFx = 18, kTareFy = 19, kTareFz = 20, kTareMz = 21;
inline constexpr std::size_t kCount = 22;
}  // namespace trace
// KEY_HELLO_* (one per link) and KEY_SESSION
namespace key {
inline constexpr std::size_t kLink = 2, kKeyId = 3, kNonceLo = 4, kNonceHi = 5;
inline constexpr std::size_t kHelloMacLo = 6, kHelloMacHi = 7, kHelloCount = 8;
inline constexpr std::size_t kSessionLo = 6, kSessionHi = 7, kSessionMacLo = 8, kSessionMacHi = 9, kCycleHi = 10;
inline constexpr std::size_t kSessionCount = 11;
}  // namespace key
}  // namespace sig

namespace detail {
/// The message table (protocol.cc), constant-initialized: message() is a load, not a call.
extern const std::array<MessageDef, kMessageCount> kMessageTable;
}  // namespace detail

inline const std::array<MessageDef, kMessageCount>& messages() noexcept { return detail::kMessageTable; }
inline const MessageDef& message(Msg m) noexcept { return detail::kMessageTable[static_cast<std::size_t>(m)]; }
/// Index of the message with this CAN ID, or kMessageCount when unknown.
std::size_t message_index(std::uint32_t id) noexcept;

struct ValueName {
  std::int64_t value;
  const char* name;
};
struct ValueTable {
  const char* name;
  const ValueName* values;
  std::uint8_t count;
};
const ValueTable* value_tables(std::size_t* count) noexcept;

// ----------------------------------------------------------------- codec

/// CRC-16/CCITT-FALSE over `data` continuing from `crc` (init 0xFFFF).
std::uint16_t crc16_ccitt_false(const std::uint8_t* data, std::size_t len, std::uint16_t crc = 0xFFFF) noexcept;

/// The E2E CRC of a frame of message `m` (bytes 2..len-1, then the data ID).
std::uint16_t e2e_crc(const MessageDef& m, const std::uint8_t* data) noexcept;

/// Writes raw bits of one signal (Intel byte order). `raw` is two's complement for signed.
void put_raw(std::uint8_t* data, const SignalDef& s, std::uint64_t raw) noexcept;
std::uint64_t get_raw(const std::uint8_t* data, const SignalDef& s) noexcept;

/// Physical -> raw with rounding and saturation to the signal's raw range
/// (excluding the NA raw value); NaN encodes as NA when the signal has one, else 0.
std::uint64_t to_raw(const SignalDef& s, double physical) noexcept;
/// Raw -> physical; NA raw -> NaN.
double to_physical(const SignalDef& s, std::uint64_t raw) noexcept;

/// Sets id, len, FD and BRS of a frame of message `def` and zeroes every data
/// byte (the MAC's too, until sealed); returns the data. Both codecs start here.
std::uint8_t* start_frame(const MessageDef& def, CanFrame* out) noexcept;

/// Encodes `values` (one physical value per signal, indices as in sig::) into a
/// frame of message `m` with alive counter `counter`; the CRC and counter
/// entries of `values` are ignored. Sets id, len, fd, brs. In a multiplexed
/// message the page is values[selector]; only that page's signals are written.
/// MAC signals are written like any other (zero until authentication fills them).
void encode(Msg m, const double* values, std::uint8_t counter, CanFrame* out) noexcept;

/// Decodes every signal of message `m` into `values` (size >= signal_count);
/// signals of another page than the frame's decode to NaN.
void decode(Msg m, const CanFrame& f, double* values) noexcept;

/// Index of the page selector signal of `m`, or signal_count when not multiplexed.
std::size_t mux_selector(const MessageDef& m) noexcept;

/// Writes the E2E CRC of the frame (bytes 0..1) over its bytes as they are.
void write_e2e_crc(const MessageDef& m, CanFrame* f) noexcept;

/// Integrity of a received frame of message `m`: length, then CRC.
enum class Integrity : std::uint8_t { kOk = 0, kBadLength = 1, kBadCrc = 2 };
Integrity check_integrity(const MessageDef& m, const CanFrame& f) noexcept;

}  // namespace cutbox::proto
