#include "cutbox/protocol.h"

#include <cmath>
#include <limits>

namespace cutbox::proto {
namespace {

// Resolutions (DESIGN.md): positions 0.1 um, yaw 0.1 urad, velocities 1 um/s
// and 1 urad/s (the slave's int24: 1 um/s and 2 urad/s), forces 0.1 mN, torques
// 0.01 mNm; int32 (int24) with the most negative raw value reserved for "not
// available".
//
// Frames v2 (DESIGN.md "Frames v2"): one table for CONTROL_SPEC 7 and 8 and the
// security profile. Every authenticated frame ends in a 64-bit MAC (MacLo,
// MacHi; zero until authentication fills it) that the CRC covers.
//   MASTER_CMD, SLAVE_CMD    32 bytes   MAC 24..31
//   MASTER_STATE             64         MAC 56..63
//   SLAVE_STATE              64         velocities int24, MAC 56..63
//   OPERATOR_CMD             24         console ID, 16-bit Seq, Session, MAC 16..23
//   BOX_STATUS               64         page 0 / page 1 (every 10th), MAC 56..63
//   BOX_TRACE                64         not authenticated; tare bias multiplexed
//   KEY_HELLO_* / KEY_SESSION 24 / 32   the key handshake, low rate
constexpr double kPos = 1e-7;
constexpr double kVel = 1e-6;
constexpr double kYawRate24 = 2e-6;
constexpr double kForce = 1e-4;
constexpr double kTorque = 1e-5;
constexpr double kI32Max = 2147483647.0;
constexpr double kI24Max = 8388607.0;
constexpr double kI16Max = 32767.0;

#define CUTBOX_E2E_HEADER                                                                                     \
  {                                                                                                           \
      "E2E_CRC", 0,     16,      false,                                                                       \
      1.0,       0.0,   0.0,     65535.0,                                                                     \
      "",        false, nullptr, "CRC-16/CCITT-FALSE over bytes 2..len-1 then the data ID (low byte first)"}, \
  {                                                                                                           \
    "E2E_Counter", 16, 8, false, 1.0, 0.0, 0.0, 255.0, "", false, nullptr, "alive counter, +1 per frame"      \
  }

#define CUTBOX_I32(name, start, scale, unit, comment) \
  { name, start, 32, true, scale, 0.0, -kI32Max*(scale), kI32Max*(scale), unit, true, nullptr, comment }
#define CUTBOX_I24(name, start, scale, unit, comment) \
  { name, start, 24, true, scale, 0.0, -kI24Max*(scale), kI24Max*(scale), unit, true, nullptr, comment }
#define CUTBOX_I16_MUX(name, start, scale, unit, comment, page) \
  { name, start, 16, true, scale, 0.0, -kI16Max*(scale), kI16Max*(scale), unit, true, nullptr, comment, page }
#define CUTBOX_U(name, start, len, comment) \
  { name, start, len, false, 1.0, 0.0, 0.0, static_cast<double>((1ULL << (len)) - 1ULL), "", false, nullptr, comment }
#define CUTBOX_U_MUX(name, start, len, comment, page)                                                                 \
  {                                                                                                                   \
    name, start, len, false, 1.0, 0.0, 0.0, static_cast<double>((1ULL << (len)) - 1ULL), "", false, nullptr, comment, \
        page                                                                                                          \
  }
#define CUTBOX_MAC(start, page)                                                                                 \
  CUTBOX_U_MUX("MacLo", start, 32, "AES-128-CMAC truncated to 64 bits, low word (0: not authenticated)", page), \
      CUTBOX_U_MUX("MacHi", (start) + 32, 32, "AES-128-CMAC truncated to 64 bits, high word", page)

constexpr SignalDef kCmdSignals[] = {
    CUTBOX_E2E_HEADER,
    {"Enable", 24, 1, false, 1.0, 0.0, 0.0, 1.0, "", false, nullptr,
     "1: apply the wrench; 0: master zero wrench, slave HOLD"},
    {"BoxState", 28, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, "State", "supervisor state of the box"},
    {"Cycle", 32, 32, false, 1.0, 0.0, 0.0, 4294967295.0, "", false, nullptr,
     "box cycle counter: the SYNC the node echoes in its state frame"},
    CUTBOX_I32("Fx", 64, kForce, "N", "commanded force x, F_b"),
    CUTBOX_I32("Fy", 96, kForce, "N", "commanded force y, F_b"),
    CUTBOX_I32("Fz", 128, kForce, "N", "commanded force z, F_b (z_b up)"),
    CUTBOX_I32("Mz", 160, kTorque, "Nm", "commanded torque about +z_b"),
    CUTBOX_MAC(192, kMuxAlways),
};

#define CUTBOX_STATE_HEAD                                                                                        \
  CUTBOX_E2E_HEADER,                                                                                             \
      {"Deadman", 24, 1, false, 1.0, 0.0, 0.0, 1.0, "", false, nullptr, "master: enabling button pressed"},      \
      {"NodeFault", 25, 1, false, 1.0, 0.0, 0.0, 1.0, "", false, nullptr, "the node reports a fault"},           \
      {"Enabled", 26,  1,  false, 1.0,     0.0,                                                                  \
       0.0,       1.0, "", false, nullptr, "the node applies the box's wrench (0: safe: zero force / HOLD)"},    \
      {"Limited", 27,  1,  false, 1.0,     0.0,                                                                  \
       0.0,       1.0, "", false, nullptr, "the node bounded the applied wrench or its rate by its own limits"}, \
      {"Buttons", 32,    8,  false, 1.0,     0.0,                                                                \
       0.0,       255.0, "", false, nullptr, "master buttons, bit field (device contract: bit 0 clutch)"},       \
      {"NodeFaultCode", 40, 8, false, 1.0, 0.0, 0.0, 255.0, "", false, nullptr, "the node's own fault code"},    \
      {"EchoCycle", 64,           32, false, 1.0,     0.0,                                                       \
       0.0,         4294967295.0, "", false, nullptr, "Cycle of the command frame this state answers"},          \
      CUTBOX_I32("Px", 96, kPos, "m", "tool position x, F_b"),                                                   \
      CUTBOX_I32("Py", 128, kPos, "m", "tool position y, F_b"),                                                  \
      CUTBOX_I32("Pz", 160, kPos, "m", "tool position z, F_b (z_b up)"),                                         \
      CUTBOX_I32("Yaw", 192, kPos, "rad", "yaw about +z_b from x_b to the cutting direction, (-pi, pi]")

constexpr SignalDef kMasterStateSignals[] = {
    CUTBOX_STATE_HEAD,
    CUTBOX_I32("Vx", 224, kVel, "m/s", "tool velocity x, F_b"),
    CUTBOX_I32("Vy", 256, kVel, "m/s", "tool velocity y, F_b"),
    CUTBOX_I32("Vz", 288, kVel, "m/s", "tool velocity z, F_b"),
    CUTBOX_I32("YawRate", 320, kVel, "rad/s", "yaw rate about +z_b"),
    CUTBOX_MAC(448, kMuxAlways),
};

constexpr SignalDef kSlaveStateSignals[] = {
    CUTBOX_STATE_HEAD,
    CUTBOX_I24("Vx", 224, kVel, "m/s", "tool velocity x, F_b"),
    CUTBOX_I24("Vy", 248, kVel, "m/s", "tool velocity y, F_b"),
    CUTBOX_I24("Vz", 272, kVel, "m/s", "tool velocity z, F_b"),
    CUTBOX_I24("YawRate", 296, kYawRate24, "rad/s", "yaw rate about +z_b"),
    CUTBOX_MAC(448, kMuxAlways),
    CUTBOX_I32("Fex", 320, kForce, "N", "wrench of the environment ON the blade, x, F_b"),
    CUTBOX_I32("Fey", 352, kForce, "N", "wrench of the environment ON the blade, y, F_b"),
    CUTBOX_I32("Fez", 384, kForce, "N", "environment force z: pressing into the work piece gives > 0"),
    CUTBOX_I32("Mez", 416, kTorque, "Nm", "environment torque about +z_b"),
    {"ChainClosed", 28, 1, false, 1.0, 0.0, 0.0, 1.0, "", false, nullptr,
     "the robot's enabling chain (hard-wired e-stop and enabling device) is closed"},
};

constexpr SignalDef kOperatorSignals[] = {
    CUTBOX_E2E_HEADER,
    {"Request", 24, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, "Request", "the request"},
    {"Mode", 28, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, "Mode", "mode for engage"},
    CUTBOX_U("ConsoleId", 32, 2, "console (0..3): each has its own Seq"),
    CUTBOX_U("Arg", 40, 8, "request argument (PROFILE: the profile index)"),
    CUTBOX_U("Seq", 48, 16, "request sequence of this console: a request counts once, when it advances by 1..seq_window"),
    CUTBOX_U("SessionLo", 64, 32, "the box Session this request is for (BOX_STATUS page 1), low word"),
    CUTBOX_U("SessionHi", 96, 32, "the box Session, high word"),
    CUTBOX_MAC(128, kMuxAlways),
};

constexpr std::int8_t kP0 = 0;
constexpr std::int8_t kP1 = 1;

constexpr SignalDef kStatusSignals[] = {
    CUTBOX_E2E_HEADER,
    {"State", 24, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, "State", "supervisor state"},
    {"Mode", 28, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, "Mode", "active mode"},
    {"Phase", 32, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, "Phase", "engage phase"},
    {"Page", 36, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, nullptr, "status page (multiplexor)", kMuxSelector},
    {"FaultCode", 40, 8, false, 1.0, 0.0, 0.0, 255.0, "", false, "FaultCode", "latched fault"},
    {"Cycle", 96, 32, false, 1.0, 0.0, 0.0, 4294967295.0, "", false, nullptr, "box cycle counter"},
    CUTBOX_MAC(448, kMuxAlways),
    // page 0: every status frame but every 10th
    {"Event", 48, 8, false, 1.0, 0.0, 0.0, 255.0, "", false, "Event", "last supervisor event", kP0},
    {"FaultSub", 56, 16, false, 1.0, 0.0, 0.0, 65535.0, "", false, nullptr, "first cause of the fault", kP0},
    {"AbsentNodes", 72, 8, false, 1.0, 0.0, 0.0, 255.0, "", false, nullptr, "bit 0 master, bit 1 slave", kP0},
    {"LimitFlags", 80, 16, false, 1.0, 0.0, 0.0, 65535.0, "", false, nullptr, "limiters that acted this cycle", kP0},
    {"FaultCycle", 128, 32, false, 1.0, 0.0, 0.0, 4294967295.0, "", false, nullptr, "cycle the fault latched", kP0},
    {"MissedDeadlines", 160, 32, false, 1.0, 0.0, 0.0, 4294967295.0, "", false, nullptr, "since boot", kP0},
    {"MasterAge", 192, 16, false, 1e-6, 0.0, 0.0, 0.065535, "s", false, nullptr,
     "age of the master state used (saturates)", kP0},
    {"SlaveAge", 208, 16, false, 1e-6, 0.0, 0.0, 0.065535, "s", false, nullptr,
     "age of the slave state used (saturates)", kP0},
    {"E2eBadTotal", 224, 32, false, 1.0, 0.0, 0.0, 4294967295.0, "", false, nullptr, "bad frames since boot", kP0},
    {"WakeLatencyMax", 256, 16, false, 1e-6, 0.0, 0.0, 0.065535, "s", false, nullptr,
     "loop wake-up latency, max over the last status period", kP0},
    {"WakeLatencyAvg", 272, 16, false, 1e-6, 0.0, 0.0, 0.065535, "s", false, nullptr,
     "loop wake-up latency, mean over the last status period", kP0},
    {"ComputeMax", 288, 16, false, 1e-6, 0.0, 0.0, 0.065535, "s", false, nullptr,
     "cycle compute time, max over the last status period", kP0},
    {"ModeChangeIgnored", 304, 16, false, 1.0, 0.0, 0.0, 65535.0, "", false, nullptr, "requests ignored outside IDLE",
     kP0},
    {"RxUnknown", 320, 16, false, 1.0, 0.0, 0.0, 65535.0, "", false, nullptr, "frames with unknown IDs", kP0},
    {"TxFailed", 336, 16, false, 1.0, 0.0, 0.0, 65535.0, "", false, nullptr, "sends refused since boot", kP0},
    {"MasterAgeCycles", 352, 8, false, 1.0, 0.0, 0.0, 255.0, "", false, nullptr,
     "echo age of the newest master state: box cycles since the command it answers", kP0},
    {"SlaveAgeCycles", 360, 8, false, 1.0, 0.0, 0.0, 255.0, "", false, nullptr,
     "echo age of the newest slave state: box cycles since the command it answers", kP0},
    CUTBOX_U_MUX("MasterEnabled", 368, 1, "the master's newest state reports Enabled", kP0),
    CUTBOX_U_MUX("SlaveEnabled", 369, 1, "the slave's newest state reports Enabled", kP0),
    CUTBOX_U_MUX("ChainClosed", 370, 1, "the slave reports its enabling chain closed", kP0),
    CUTBOX_U_MUX("MasterLimited", 371, 1, "the master reports Limited", kP0),
    CUTBOX_U_MUX("SlaveLimited", 372, 1, "the slave reports Limited", kP0),
    CUTBOX_U_MUX("ForeignSender", 373, 1, "a frame with an ID only the box sends was received (block_hold_ms)", kP0),
    CUTBOX_U_MUX("MasterEchoFresh", 374, 1, "the master's state answers a recent command (age 1..echo_max_age)", kP0),
    CUTBOX_U_MUX("SlaveEchoFresh", 375, 1, "the slave's state answers a recent command (age 1..echo_max_age)", kP0),
    CUTBOX_U_MUX("RxDropped", 376, 16, "frames dropped beyond a bus's drain budget or a stall's capacity", kP0),
    CUTBOX_U_MUX("ForeignId", 392, 16, "CAN ID of the last foreign sender's frame", kP0),
    CUTBOX_U_MUX("RxWrongBus", 408, 16, "frames received on an interface that is not their own", kP0),
    {"BlockedBy", 424, 8, false, 1.0, 0.0, 0.0, 255.0, "", false, "Event",
     "what would refuse an engage now (REFUSED_*; NONE: nothing)", kP0},
    // page 1: every 10th status frame
    CUTBOX_U_MUX("Seq0", 48, 16, "last Seq consumed from console 0", kP1),
    CUTBOX_U_MUX("Seq1", 64, 16, "last Seq consumed from console 1", kP1),
    CUTBOX_U_MUX("Seq2", 80, 16, "last Seq consumed from console 2", kP1),
    CUTBOX_U_MUX("Seq3", 128, 16, "last Seq consumed from console 3", kP1),
    CUTBOX_U_MUX("SeqValid", 144, 4, "bit n: console n has a consumed Seq this session", kP1),
    CUTBOX_U_MUX("Profile", 152, 8, "active constraint profile", kP1),
    CUTBOX_U_MUX("SessionLo", 160, 32, "this boot's Session (OS random source), low word", kP1),
    CUTBOX_U_MUX("SessionHi", 192, 32, "this boot's Session, high word", kP1),
    CUTBOX_U_MUX("MasterKeyId", 224, 8, "key ID of the master link (0: none)", kP1),
    CUTBOX_U_MUX("SlaveKeyId", 232, 8, "key ID of the slave link (0: none)", kP1),
    CUTBOX_U_MUX("ConsoleKeyId", 240, 8, "key ID of the console link (0: none)", kP1),
    CUTBOX_U_MUX("AuthBadMaster", 256, 16, "master frames with a good CRC and a wrong MAC", kP1),
    CUTBOX_U_MUX("AuthBadSlave", 272, 16, "slave frames with a good CRC and a wrong MAC", kP1),
    CUTBOX_U_MUX("AuthBadConsole", 288, 16, "console frames with a good CRC and a wrong MAC", kP1),
    CUTBOX_U_MUX("NotKeyed", 304, 16, "MAC failures inside a link's keying window", kP1),
    CUTBOX_I16_MUX("TareFx", 320, 1e-3, "N", "tare bias b_e x (tool frame)", kP1),
    CUTBOX_I16_MUX("TareFy", 336, 1e-3, "N", "tare bias b_e y (tool frame)", kP1),
    CUTBOX_I16_MUX("TareFz", 352, 1e-3, "N", "tare bias b_e z", kP1),
    CUTBOX_I16_MUX("TareMz", 368, 1e-4, "Nm", "tare bias b_e torque", kP1),
};

constexpr SignalDef kTraceSignals[] = {
    CUTBOX_E2E_HEADER,
    {"Cycle", 32, 32, false, 1.0, 0.0, 0.0, 4294967295.0, "", false, nullptr, "box cycle counter"},
    CUTBOX_I32("PsdX", 64, kPos, "m", "desired slave position x"),
    CUTBOX_I32("PsdY", 96, kPos, "m", "desired slave position y"),
    CUTBOX_I32("PsdZ", 128, kPos, "m", "desired slave position z"),
    CUTBOX_I32("PsdYaw", 160, kPos, "rad", "desired slave yaw (continuous)"),
    CUTBOX_I32("TauCx", 192, kForce, "N", "constraint force on the master x"),
    CUTBOX_I32("TauCy", 224, kForce, "N", "constraint force on the master y"),
    // v2: tau_c has no z component in any mode (tau_lm lies along n_lm, in the
    // plane), so its slot carries the tare bias, one component per frame.
    {"TareSel", 256, 2, false, 1.0, 0.0, 0.0, 3.0, "", false, nullptr,
     "which tare bias component this frame carries (cycle mod 4)", kMuxSelector},
    CUTBOX_I32("TauCMz", 288, kTorque, "Nm", "constraint torque on the master (pivot spring)"),
    CUTBOX_I32("Dtot", 320, kPos, "m", "travel debt d_tot (7)"),
    CUTBOX_I32("Pivot", 352, kPos, "rad", "pivot a_md (12)"),
    {"Ramp", 24, 8, false, 0.004, 0.0, 0.0, 1.02, "", false, nullptr, "engage ramp factor s"},
    CUTBOX_I32("FmX", 384, kForce, "N", "master command sent, x"),
    CUTBOX_I32("FmY", 416, kForce, "N", "master command sent, y"),
    CUTBOX_I32("FmZ", 448, kForce, "N", "master command sent, z"),
    CUTBOX_I32("MmZ", 480, kTorque, "Nm", "master command sent, torque"),
    {"TareBiasFx", 264, 24, true, 1e-3, 0.0, -kI24Max * 1e-3, kI24Max * 1e-3, "N", true, nullptr,
     "tare bias b_e x (tool frame)", 0},
    {"TareBiasFy", 264, 24, true, 1e-3, 0.0, -kI24Max * 1e-3, kI24Max * 1e-3, "N", true, nullptr,
     "tare bias b_e y (tool frame)", 1},
    {"TareBiasFz", 264, 24, true, 1e-3, 0.0, -kI24Max * 1e-3, kI24Max * 1e-3, "N", true, nullptr, "tare bias b_e z", 2},
    {"TareBiasMz", 264, 24, true, 1e-4, 0.0, -kI24Max * 1e-4, kI24Max * 1e-4, "Nm", true, nullptr,
     "tare bias b_e torque", 3},
};

constexpr SignalDef kKeyHelloSignals[] = {
    CUTBOX_E2E_HEADER,
    CUTBOX_U("Link", 24, 8, "0 master, 1 slave, 2 console"),
    CUTBOX_U("KeyId", 32, 8, "ID of the long-term key this frame is MACed with"),
    CUTBOX_U("NonceLo", 64, 32, "the link's current 64-bit Nonce, low word"),
    CUTBOX_U("NonceHi", 96, 32, "Nonce, high word"),
    CUTBOX_MAC(128, kMuxAlways),
};

constexpr SignalDef kKeySessionSignals[] = {
    CUTBOX_E2E_HEADER,
    CUTBOX_U("Link", 24, 8, "0 master, 1 slave, 2 console"),
    CUTBOX_U("KeyId", 32, 8, "ID of the long-term key this frame is MACed with"),
    CUTBOX_U("NonceLo", 64, 32, "the Nonce of the KEY_HELLO answered, low word"),
    CUTBOX_U("NonceHi", 96, 32, "Nonce, high word"),
    CUTBOX_U("SessionLo", 128, 32, "the box's Session, low word"),
    CUTBOX_U("SessionHi", 160, 32, "Session, high word"),
    CUTBOX_MAC(192, kMuxAlways),
    CUTBOX_U("CycleHi", 40, 16,
             "high word of the box's 64-bit cycle + 2^31 when sent: a node's first command is the cycle nearest to CycleHi << 32"),
};

#undef CUTBOX_E2E_HEADER
#undef CUTBOX_I32
#undef CUTBOX_I24
#undef CUTBOX_I16_MUX
#undef CUTBOX_U
#undef CUTBOX_U_MUX
#undef CUTBOX_MAC
#undef CUTBOX_STATE_HEAD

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
};

template <std::size_t N>
constexpr std::uint8_t values_of(const ValueName (&)[N]) {
  return static_cast<std::uint8_t>(N);
}

constexpr ValueTable kValueTables[] = {
    {"State", kStateValues, values_of(kStateValues)},     {"Mode", kModeValues, values_of(kModeValues)},
    {"Phase", kPhaseValues, values_of(kPhaseValues)},     {"Request", kRequestValues, values_of(kRequestValues)},
    {"FaultCode", kFaultValues, values_of(kFaultValues)}, {"Event", kEventValues, values_of(kEventValues)},
};

std::uint64_t mask_of(std::uint8_t length) noexcept {
  return length >= 64 ? ~std::uint64_t{0} : ((std::uint64_t{1} << length) - 1U);
}

}  // namespace

const std::array<MessageDef, kMessageCount>& messages() noexcept { return kMessages; }

const MessageDef& message(Msg m) noexcept { return kMessages[static_cast<std::size_t>(m)]; }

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

// CRC-16/CCITT-FALSE (poly 0x1021, MSB first), one table lookup per byte: the
// table is the bitwise CRC of each byte value, computed at compile time.
constexpr std::array<std::uint16_t, 256> make_crc_table() noexcept {
  std::array<std::uint16_t, 256> t{};
  for (unsigned v = 0; v < 256U; ++v) {
    unsigned crc = v << 8U;
    for (int b = 0; b < 8; ++b) {
      crc = (crc & 0x8000U) != 0 ? ((crc << 1U) ^ 0x1021U) : (crc << 1U);
    }
    t[v] = static_cast<std::uint16_t>(crc & 0xFFFFU);
  }
  return t;
}
constexpr std::array<std::uint16_t, 256> kCrcTable = make_crc_table();
static_assert(kCrcTable[1] == 0x1021U && kCrcTable[0x80] == 0x9188U, "CRC-16/CCITT-FALSE table");

}  // namespace

std::uint16_t crc16_ccitt_false(const std::uint8_t* data, std::size_t len, std::uint16_t crc) noexcept {
  unsigned c = crc;
  for (std::size_t i = 0; i < len; ++i) {
    c = ((c << 8U) ^ kCrcTable[((c >> 8U) ^ data[i]) & 0xFFU]) & 0xFFFFU;
  }
  return static_cast<std::uint16_t>(c);
}

std::uint16_t e2e_crc(const MessageDef& m, const std::uint8_t* data) noexcept {
  std::uint16_t crc = crc16_ccitt_false(data + 2, static_cast<std::size_t>(m.len) - 2U);
  const std::uint8_t id_bytes[2] = {static_cast<std::uint8_t>(m.data_id & 0xFFU),
                                    static_cast<std::uint8_t>(m.data_id >> 8U)};
  return crc16_ccitt_false(id_bytes, 2, crc);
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
  if (s.is_signed) {
    const std::int64_t lo = -(std::int64_t{1} << (s.length - 1U));
    const std::int64_t hi = (std::int64_t{1} << (s.length - 1U)) - 1;
    const std::int64_t lo_valid = s.has_na ? lo + 1 : lo;
    std::int64_t r = 0;
    if (std::isnan(physical)) {
      r = s.has_na ? lo : 0;
    } else {
      const double x = std::round((physical - s.offset) / s.scale);
      r = x <= static_cast<double>(lo_valid) ? lo_valid
                                             : (x >= static_cast<double>(hi) ? hi : static_cast<std::int64_t>(x));
    }
    return static_cast<std::uint64_t>(r) & mask_of(s.length);
  }
  const std::uint64_t hi = mask_of(s.length);
  if (std::isnan(physical)) {
    return 0;
  }
  const double x = std::round((physical - s.offset) / s.scale);
  if (x <= 0.0) {
    return 0;
  }
  return x >= static_cast<double>(hi) ? hi : static_cast<std::uint64_t>(x);
}

double to_physical(const SignalDef& s, std::uint64_t raw) noexcept {
  if (s.length == 0 || s.length > 64) {
    return std::numeric_limits<double>::quiet_NaN();  // no such signal in the table (a test checks it)
  }
  if (s.is_signed) {
    const std::uint64_t sign = std::uint64_t{1} << (s.length - 1U);
    const std::int64_t v =
        (raw & sign) != 0 ? static_cast<std::int64_t>(raw | ~mask_of(s.length)) : static_cast<std::int64_t>(raw);
    if (s.has_na && v == -static_cast<std::int64_t>(sign)) {
      return std::numeric_limits<double>::quiet_NaN();
    }
    return static_cast<double>(v) * s.scale + s.offset;
  }
  return static_cast<double>(raw) * s.scale + s.offset;
}

std::size_t mux_selector(const MessageDef& m) noexcept {
  for (std::size_t i = 0; i < m.signal_count; ++i) {
    if (m.signals[i].mux == kMuxSelector) {
      return i;
    }
  }
  return m.signal_count;
}

void encode(Msg m, const double* values, std::uint8_t counter, CanFrame* out) noexcept {
  const MessageDef& def = message(m);
  out->id = def.id;
  out->len = def.len;
  out->fd = true;
  out->brs = true;
  out->data.fill(0);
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
  const std::uint16_t crc = e2e_crc(def, out->data.data());
  out->data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
  out->data[1] = static_cast<std::uint8_t>(crc >> 8U);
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

Integrity check_integrity(const MessageDef& m, const CanFrame& f) noexcept {
  if (f.len != m.len || !f.fd) {
    return Integrity::kBadLength;
  }
  const std::uint16_t got = static_cast<std::uint16_t>(f.data[0] | (f.data[1] << 8U));
  return got == e2e_crc(m, f.data.data()) ? Integrity::kOk : Integrity::kBadCrc;
}

}  // namespace cutbox::proto
