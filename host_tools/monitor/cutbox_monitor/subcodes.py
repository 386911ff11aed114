"""A fault's sub-code in words, as firmware/include/cutbox/fault_subcodes.h
defines it (CONTROL_SPEC 6: every fault carries its first cause).

tests/monitor/test_monitor.py reads fault_subcodes.h and checks that every
constant there has its word here, with the same value, so the two cannot drift.
"""

from __future__ import annotations

# fault_subcodes.h constant -> (value, words); grouped by the faults that use them.
PARAM_IMAGE = {
    "kParamImageMissing": (0x0101, "no parameter image"),
    "kParamImageCrc": (0x0102, "image CRC mismatch"),
    "kParamImageVersion": (0x0103, "image format version not supported"),
    "kParamImageSchema": (0x0104, "image for another parameter schema"),
    "kParamImageLength": (0x0105, "image length wrong"),
    "kParamImageMagic": (0x0106, "not a parameter image (magic)"),
    "kParamImageBadBool": (0x0107, "a bool byte other than 0 or 1"),
    "kParamStoreUnreadable": (0x0108, "parameter store unreadable"),
    "kParamTarget": (0x0109, "an emulator image without --emulator"),
}
SPEED = {
    "kSpeedSlaveLinear": (1, "slave linear speed"), "kSpeedSlaveYaw": (2, "slave yaw rate"),
    "kSpeedMasterLinear": (3, "master linear speed"), "kSpeedMasterYaw": (4, "master yaw rate"),
    "kStepSlaveLinear": (5, "slave position step"), "kStepSlaveYaw": (6, "slave yaw step"),
    "kStepMasterLinear": (7, "master position step"), "kStepMasterYaw": (8, "master yaw step"),
}
WORKSPACE = {
    "kWsXMin": (1, "x below the workspace"), "kWsXMax": (2, "x above the workspace"),
    "kWsYMin": (3, "y below the workspace"), "kWsYMax": (4, "y above the workspace"),
    "kWsZMin": (5, "z below the workspace"), "kWsZMax": (6, "z above the workspace"),
}
TRACKING = {
    "kTrackDebt": (1, "constraint debt |d_tot|"), "kTrackPosition": (2, "position error |t_sd - t_s|"),
    "kTrackYaw": (3, "yaw error |a_sd - a_s|"),
}
OUTPUT = {
    "kOutMasterForce": (1, "master force"), "kOutMasterTorque": (2, "master torque"),
    "kOutSlaveForce": (3, "slave force"), "kOutSlaveTorque": (4, "slave torque"),
}
NAN = {
    "kNanMasterInput": (1, "master input"), "kNanSlaveInput": (2, "slave input"),
    "kNanMasterOutput": (3, "master output"), "kNanSlaveOutput": (4, "slave output"),
}
BUS = {
    "kBusOff": (1, "bus-off"), "kBusErrorPassive": (2, "error-passive"),
    "kBusControllerProblem": (3, "controller problem"), "kBusTxOverflow": (4, "transmit queue full"),
}
TIMEOUT = {
    "kTimeoutSilent": (1, "silent while armed"), "kTimeoutNeverSeen": (2, "never heard"),
    "kTimeoutStaleEcho": (3, "no state answered a recent command (stale echo)"),
}
DISABLED = {
    "kDisabledNoAck": (1, "no Enabled = 1 acknowledgement in time"),
    "kDisabledStillEnabled": (2, "still enabled after the box commanded 0"),
    "kDisabledDropped": (3, "dropped Enabled while commanded on"),
}
#: E2E verdicts (fault_subcodes.h's comment on *_E2E: the frame that crossed the bound).
E2E = {2: "CRC", 3: "length", 4: "counter jump", 5: "babbling", 6: "echo age 0 or ahead", 7: "wrong interface",
       8: "same-counter twin"}
BUS_NAMES = {0: "master bus", 1: "slave bus", 2: "trace bus", 3: "console bus"}

ALL = {**PARAM_IMAGE, **SPEED, **WORKSPACE, **TRACKING, **OUTPUT, **NAN, **BUS, **TIMEOUT, **DISABLED,
       "kParamEnvelope": (0x3000, "outside the cell's safety envelope")}


def _by_value(table: dict) -> dict:
    return {v: w for v, w in table.values()}


_TABLES = {
    "OVERSPEED": _by_value(SPEED), "WORKSPACE": _by_value(WORKSPACE), "TRACKING": _by_value(TRACKING),
    "OUTPUT_LIMIT": _by_value(OUTPUT), "NON_FINITE": _by_value(NAN),
    "MASTER_TIMEOUT": _by_value(TIMEOUT), "SLAVE_TIMEOUT": _by_value(TIMEOUT),
    "MASTER_DISABLED": _by_value(DISABLED), "SLAVE_DISABLED": _by_value(DISABLED),
    "MASTER_E2E": E2E, "SLAVE_E2E": E2E,
}


def words(fault: str, sub: int, param_names=None) -> str:
    """The sub-code of FAULT(fault) in words; param_names (index -> parameter
    name, from the image's schema) names the field of a PARAM_INVALID range or
    envelope failure when given."""
    sub = int(sub)
    if fault in ("NONE", ""):
        return ""
    if fault in _TABLES:
        return _TABLES[fault].get(sub, f"sub-code {sub}")
    if fault == "PARAM_INVALID":
        image = _by_value(PARAM_IMAGE)
        if sub in image:
            return image[sub]
        kind, index = sub & 0xF000, sub & 0x0FFF
        name = (param_names or {}).get(index, f"parameter #{index}")
        if kind == 0x1000:
            return f"{name} out of range"
        if kind == 0x2000:
            return f"cross-field rule #{index} broken"
        if kind == 0x3000:
            return f"{name} outside the cell's safety envelope"
        return f"sub-code 0x{sub:04X}"
    if fault == "BUS_ERROR":
        kind = _by_value(BUS).get(sub & 0xFF, f"kind {sub & 0xFF}")
        return f"{BUS_NAMES.get(sub >> 8, f'bus {sub >> 8}')}: {kind}"
    if fault in ("MASTER_NODE_FAULT", "SLAVE_NODE_FAULT"):
        return f"the node's own fault code {sub}"
    if fault == "FOREIGN_SENDER":
        return f"a frame with CAN ID 0x{sub:03X}, an ID only the box sends"
    if fault == "LOOP_OVERRUN":
        return f"{sub} missed deadlines in the window"
    if fault == "EXT_FORCE":
        return f"|f_e| = {sub / 10:.1f} N"
    if fault in ("MASTER_AUTH", "SLAVE_AUTH"):
        return f"{sub} MAC failures in the window"
    return f"sub-code {sub}"
