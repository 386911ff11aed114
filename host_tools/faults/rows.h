// The fault matrix's rows, one function per fault family (rows_<family>.cc).
// Each returns its rows tagged with their table sections (matrix.h, Section);
// the table is every family's rows in section order.
#pragma once

#include <vector>

#include "faults/matrix.h"

namespace cutbox::faults {

std::vector<Row> timing_rows();   ///< timeouts, late and stalled cycles, the lunge, the Cycle wrap
std::vector<Row> frame_rows();    ///< E2E, babbling, bus health, unknown IDs, foreign senders, bus binding
std::vector<Row> node_rows();     ///< node faults, absent nodes, HOLD ignored, Enable, the enabling chain
std::vector<Row> auth_rows();     ///< keyless replay, forged frames and requests, a rebooted node
std::vector<Row> param_rows();    ///< the parameter image and its store
std::vector<Row> limit_rows();    ///< values in the frames, motion and force, saturation, NaN / Inf (core)
std::vector<Row> request_rows();  ///< the deadman, requests' bus, Session and Seq
std::vector<Row> teleop_rows();   ///< the clutch with a node silent, the tare refused in contact or aborted

}  // namespace cutbox::faults
