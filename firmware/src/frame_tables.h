// The signal tables of every message (Frames v2, DESIGN.md): the one source of
// each signal's position, length, scale and range. Internal to the firmware
// library: protocol.cc builds the message table and the generic codec on them,
// node_codec.cc the typed codecs (frame_fields.h), whose field positions and
// scales are these entries, resolved at compile time.
#pragma once

#include "cutbox/protocol.h"

namespace cutbox::proto::tables {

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
inline constexpr double kPos = 1e-7;
inline constexpr double kVel = 1e-6;
inline constexpr double kYawRate24 = 2e-6;
inline constexpr double kForce = 1e-4;
inline constexpr double kTorque = 1e-5;
inline constexpr double kI32Max = 2147483647.0;
inline constexpr double kI24Max = 8388607.0;
inline constexpr double kI16Max = 32767.0;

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

inline constexpr SignalDef kCmdSignals[] = {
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

inline constexpr SignalDef kMasterStateSignals[] = {
    CUTBOX_STATE_HEAD,
    CUTBOX_I32("Vx", 224, kVel, "m/s", "tool velocity x, F_b"),
    CUTBOX_I32("Vy", 256, kVel, "m/s", "tool velocity y, F_b"),
    CUTBOX_I32("Vz", 288, kVel, "m/s", "tool velocity z, F_b"),
    CUTBOX_I32("YawRate", 320, kVel, "rad/s", "yaw rate about +z_b"),
    CUTBOX_MAC(448, kMuxAlways),
};

inline constexpr SignalDef kSlaveStateSignals[] = {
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

inline constexpr SignalDef kOperatorSignals[] = {
    CUTBOX_E2E_HEADER,
    {"Request", 24, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, "Request", "the request"},
    {"Mode", 28, 4, false, 1.0, 0.0, 0.0, 15.0, "", false, "Mode", "mode for engage"},
    CUTBOX_U("ConsoleId", 32, 2, "console (0..3): each has its own Seq"),
    CUTBOX_U("Arg", 40, 8, "request argument (PROFILE: the profile index)"),
    CUTBOX_U("Seq", 48, 16,
             "request sequence of this console: a request counts once, when it advances by 1..seq_window"),
    CUTBOX_U("SessionLo", 64, 32, "the box Session this request is for (BOX_STATUS page 1), low word"),
    CUTBOX_U("SessionHi", 96, 32, "the box Session, high word"),
    CUTBOX_MAC(128, kMuxAlways),
};

inline constexpr std::int8_t kP0 = 0;
inline constexpr std::int8_t kP1 = 1;

inline constexpr SignalDef kStatusSignals[] = {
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

inline constexpr SignalDef kTraceSignals[] = {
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

inline constexpr SignalDef kKeyHelloSignals[] = {
    CUTBOX_E2E_HEADER,
    CUTBOX_U("Link", 24, 8, "0 master, 1 slave, 2 console"),
    CUTBOX_U("KeyId", 32, 8, "ID of the long-term key this frame is MACed with"),
    CUTBOX_U("NonceLo", 64, 32, "the link's current 64-bit Nonce, low word"),
    CUTBOX_U("NonceHi", 96, 32, "Nonce, high word"),
    CUTBOX_MAC(128, kMuxAlways),
};

inline constexpr SignalDef kKeySessionSignals[] = {
    CUTBOX_E2E_HEADER,
    CUTBOX_U("Link", 24, 8, "0 master, 1 slave, 2 console"),
    CUTBOX_U("KeyId", 32, 8, "ID of the long-term key this frame is MACed with"),
    CUTBOX_U("NonceLo", 64, 32, "the Nonce of the KEY_HELLO answered, low word"),
    CUTBOX_U("NonceHi", 96, 32, "Nonce, high word"),
    CUTBOX_U("SessionLo", 128, 32, "the box's Session, low word"),
    CUTBOX_U("SessionHi", 160, 32, "Session, high word"),
    CUTBOX_MAC(192, kMuxAlways),
    CUTBOX_U("CycleHi", 40, 16,
             "high word of the box's 64-bit cycle + 2^31 when sent: a node's first command is the cycle nearest to "
             "CycleHi << 32"),
};

#undef CUTBOX_E2E_HEADER
#undef CUTBOX_I32
#undef CUTBOX_I24
#undef CUTBOX_I16_MUX
#undef CUTBOX_U
#undef CUTBOX_U_MUX
#undef CUTBOX_MAC
#undef CUTBOX_STATE_HEAD

}  // namespace cutbox::proto::tables
