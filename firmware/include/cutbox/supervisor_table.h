// The legal supervisor transitions (CONTROL_SPEC 5) in one constexpr table.
// Core moves between states only through Core::enter(), which checks it.
#pragma once

#include <array>

#include "cutbox/core_io.h"

namespace cutbox {

struct Transition {
  State from;
  State to;
};

inline constexpr std::array<Transition, 9> kLegalTransitions{{
    {State::kBoot, State::kIdle},      // parameters valid
    {State::kBoot, State::kFault},     // PARAM_INVALID
    {State::kIdle, State::kEngage},    // engage request with all guards true
    {State::kIdle, State::kFault},     // E2E, loop overrun
    {State::kEngage, State::kActive},  // ramp done
    {State::kEngage, State::kIdle},    // deadman released, disengage, align timeout
    {State::kEngage, State::kFault},
    {State::kActive, State::kIdle},  // deadman released, disengage
    {State::kActive, State::kFault},
}};

/// FAULT -> IDLE is legal only through an accepted reset; listed separately so
/// that no other path can take it.
inline constexpr Transition kResetTransition{State::kFault, State::kIdle};

constexpr bool is_legal(State from, State to) noexcept {
  for (const Transition& t : kLegalTransitions) {
    if (t.from == from && t.to == to) {
      return true;
    }
  }
  return from == kResetTransition.from && to == kResetTransition.to;
}

/// What asking for `from -> to` gives: `to` when the table allows it; else the
/// state stays `from` and the attempt is an error (Core counts it and keeps
/// the first; a debug build stops on it).
struct TransitionOutcome {
  State next;
  bool legal;
};
constexpr TransitionOutcome take_transition(State from, State to) noexcept {
  return is_legal(from, to) ? TransitionOutcome{to, true} : TransitionOutcome{from, false};
}
static_assert(take_transition(State::kIdle, State::kEngage).legal, "IDLE -> ENGAGE");
static_assert(!take_transition(State::kIdle, State::kActive).legal &&
                  take_transition(State::kIdle, State::kActive).next == State::kIdle,
              "IDLE -> ACTIVE skips the engage: refused, the state stays");

}  // namespace cutbox
