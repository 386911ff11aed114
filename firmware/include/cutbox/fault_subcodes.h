// Sub-codes carried with each fault code: the first cause (CONTROL_SPEC 6).
// Stable API like the fault codes themselves.
#pragma once

#include <cstdint>

namespace cutbox::sub {

// PARAM_INVALID: 0x1000 | field index (range), 0x2000 | rule index (cross-field),
// 0x3000 | field index (ENVELOPE: a cell image outside the safety
// envelope of envelope.h; for a cross-parameter envelope rule the field it judges,
// e.g. the damping of a stiffness/damping pair or the timeout of a travel rule),
// 0x01xx image-level reasons from the loader (drivers/, docs/param_image.md).
inline constexpr std::uint16_t kParamImageMissing = 0x0101;
inline constexpr std::uint16_t kParamImageCrc = 0x0102;
inline constexpr std::uint16_t kParamImageVersion = 0x0103;
inline constexpr std::uint16_t kParamImageSchema = 0x0104;
inline constexpr std::uint16_t kParamImageLength = 0x0105;
inline constexpr std::uint16_t kParamImageMagic = 0x0106;
// The image's bool bytes and the store itself (docs/param_image.md):
inline constexpr std::uint16_t kParamImageBadBool = 0x0107;     // a bool byte other than 0 or 1
inline constexpr std::uint16_t kParamStoreUnreadable = 0x0108;  // the store exists but cannot be read / is not a store
// The image's target and its safety envelope (CONTROL_SPEC 7 "Image and start-up"):
inline constexpr std::uint16_t kParamTarget = 0x0109;    // an emulator image without the daemon's --emulator
inline constexpr std::uint16_t kParamEnvelope = 0x3000;  // | field index: a cell image outside the envelope

// *_E2E: the E2eVerdict of the frame that crossed the bound (2 CRC, 3 length, 4 counter,
// 5 babbling, and from v2: 6 echo age 0 or ahead, 7 wrong interface, 8 same-counter twin).

// OVERSPEED
inline constexpr std::uint16_t kSpeedSlaveLinear = 1;
inline constexpr std::uint16_t kSpeedSlaveYaw = 2;
inline constexpr std::uint16_t kSpeedMasterLinear = 3;
inline constexpr std::uint16_t kSpeedMasterYaw = 4;
inline constexpr std::uint16_t kStepSlaveLinear = 5;
inline constexpr std::uint16_t kStepSlaveYaw = 6;
inline constexpr std::uint16_t kStepMasterLinear = 7;
inline constexpr std::uint16_t kStepMasterYaw = 8;

// WORKSPACE: which face of the box was crossed.
inline constexpr std::uint16_t kWsXMin = 1;
inline constexpr std::uint16_t kWsXMax = 2;
inline constexpr std::uint16_t kWsYMin = 3;
inline constexpr std::uint16_t kWsYMax = 4;
inline constexpr std::uint16_t kWsZMin = 5;
inline constexpr std::uint16_t kWsZMax = 6;

// TRACKING
inline constexpr std::uint16_t kTrackDebt = 1;      // |d_tot|
inline constexpr std::uint16_t kTrackPosition = 2;  // |t_sd - t_s|
inline constexpr std::uint16_t kTrackYaw = 3;       // |wrap(a_sd - a_s)|

// OUTPUT_LIMIT (raw law output above fault_factor x saturation)
inline constexpr std::uint16_t kOutMasterForce = 1;
inline constexpr std::uint16_t kOutMasterTorque = 2;
inline constexpr std::uint16_t kOutSlaveForce = 3;
inline constexpr std::uint16_t kOutSlaveTorque = 4;

// NON_FINITE
inline constexpr std::uint16_t kNanMasterInput = 1;
inline constexpr std::uint16_t kNanSlaveInput = 2;
inline constexpr std::uint16_t kNanMasterOutput = 3;
inline constexpr std::uint16_t kNanSlaveOutput = 4;

// BUS_ERROR: (bus index << 8) | kind
inline constexpr std::uint16_t kBusOff = 1;
inline constexpr std::uint16_t kBusErrorPassive = 2;
inline constexpr std::uint16_t kBusControllerProblem = 3;
inline constexpr std::uint16_t kBusTxOverflow = 4;

// *_NODE_FAULT: the node's own fault code.
// MASTER_TIMEOUT / SLAVE_TIMEOUT: 1 (silent while armed) or 2 (never armed).
inline constexpr std::uint16_t kTimeoutSilent = 1;
inline constexpr std::uint16_t kTimeoutNeverSeen = 2;
// v2: the node kept sending, but no state answered a recent command (echo age
// outside 1..echo_max_age) for the timeout.
inline constexpr std::uint16_t kTimeoutStaleEcho = 3;

// MASTER_DISABLED / SLAVE_DISABLED (v2, CONTROL_SPEC 7 "Enable acknowledgement")
inline constexpr std::uint16_t kDisabledNoAck = 1;         // no Enabled = 1 within enable_ack_ms of the 0 -> 1 edge
inline constexpr std::uint16_t kDisabledStillEnabled = 2;  // Enabled = 1 enable_ack_ms after the box commanded 0
inline constexpr std::uint16_t kDisabledDropped = 3;       // Enabled = 0 answering Enable = 1 after the acknowledgement

// FOREIGN_SENDER (v2): the CAN ID of the frame (an ID only the box sends).
// LOOP_OVERRUN: missed deadlines in the window (saturated to 0xFFFF).
// EXT_FORCE: |f_e| in 0.1 N units (saturated).

}  // namespace cutbox::sub
