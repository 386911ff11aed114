// Constraint profiles (CONTROL_SPEC 8): the image's slots, their checks at boot
// (names, layout, ranges, rules, scales, the envelope of a cell image), the
// PROFILE request in IDLE and the laws running on the selected profile.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core_rig.h"
#include "cutbox/core.h"
#include "cutbox/param_image.h"
#include "cutbox/profiles.h"
#include "params/param_source.h"

namespace cutbox {
namespace {

using test::Rig;

std::size_t field(const char* key) {
  for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
    if (std::string(kParamInfo[kProfileFields[j]].key) == key) {
      return j;
    }
  }
  ADD_FAILURE() << key << " is not a profile field";
  return 0;
}

/// The defaults with slot 1 a copy of profile 0 named `name`, edited by the caller.
Params with_slot1(const char* name = "soft") {
  Params p = default_params();
  EXPECT_TRUE(set_profile(p, 1, name, p));
  return p;
}

Params shipped() {
  const SourceResult r = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/params.toml");
  EXPECT_TRUE(r.ok()) << (r.errors.empty() ? "" : r.errors[0].message);
  return r.params;
}

TEST(Profiles, TheDefaultImageHoldsDefaultNoviceAndExpertInsideTheEnvelope) {
  const Params p = shipped();
  ASSERT_EQ(profile_count(p), 3u);
  EXPECT_STREQ(profile_name(p, 0).c_str(), "default");
  EXPECT_STREQ(profile_name(p, 1).c_str(), "novice");
  EXPECT_STREQ(profile_name(p, 2).c_str(), "expert");
  EXPECT_EQ(find_profile(p, "expert"), 2u);
  EXPECT_EQ(find_profile(p, "nobody"), kProfileSlots);
  EXPECT_EQ(find_profile(p, "expert2"), kProfileSlots);
  EXPECT_EQ(profile_error(p, true), 0);
  EXPECT_EQ(boot_param_error(p, 0, false), 0);
  // Profile 0 is the image's own fields, exactly today's defaults.
  const ParamProfile zero = profile_values(p, 0);
  for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
    EXPECT_EQ(zero.value[j], kParamInfo[kProfileFields[j]].default_value) << kParamInfo[kProfileFields[j]].key;
  }
  // Applying a profile writes its values and nothing else.
  const Params novice = apply_profile(p, 1);
  EXPECT_EQ(novice.unicycle.K_lm, 800.0);
  EXPECT_EQ(novice.scaling.sigma, 0.75);
  EXPECT_EQ(novice.gains.K_x, p.gains.K_x);
  EXPECT_EQ(novice.loop.period_us, p.loop.period_us);
  EXPECT_EQ(apply_profile(p, 7).unicycle.K_lm, p.unicycle.K_lm) << "no such profile: the image itself";
}

TEST(Profiles, EachBrokenProfileIsRefusedAtBootWithItsSlotAndReason) {
  {
    Params p = with_slot1("Soft");
    EXPECT_EQ(profile_error(p, false), profile_subcode(1, kProfileReasonName)) << "upper case";
  }
  {
    Params p = with_slot1("ok");
    p.profile[0].name[1] = '\x1b';  // an escape byte: refused, and never shown as itself
    EXPECT_EQ(profile_error(p, false), profile_subcode(1, kProfileReasonName));
    EXPECT_STREQ(profile_name(p, 1).c_str(), "o?");
  }
  {
    Params p = with_slot1("default");
    EXPECT_EQ(profile_error(p, false), profile_subcode(1, kProfileReasonName)) << "profile 0's name";
  }
  {
    Params p = with_slot1("soft");
    ASSERT_TRUE(set_profile(p, 2, "soft", p));
    EXPECT_EQ(profile_error(p, false), profile_subcode(2, kProfileReasonName)) << "a name twice";
  }
  {
    Params p = default_params();
    ASSERT_TRUE(set_profile(p, 2, "late", p));
    EXPECT_EQ(profile_error(p, false), profile_subcode(2, kProfileReasonLayout)) << "a gap before slot 2";
    EXPECT_EQ(profile_count(p), 1u);
  }
  {
    Params p = default_params();
    p.profile[0].value[0] = 1.0;  // an empty slot with a value
    EXPECT_EQ(profile_error(p, false), profile_subcode(1, kProfileReasonLayout));
  }
  {
    Params p = with_slot1();
    p.profile[0].value[field("unicycle.K_lm")] = 6000.0;  // schema range [0, 5000]
    const std::uint16_t code = profile_error(p, false);
    EXPECT_EQ(code, profile_subcode(1, static_cast<std::uint8_t>(field("unicycle.K_lm"))));
    EXPECT_STREQ(describe_param_subcode(code).c_str(), "profile 1: unicycle.K_lm out of range");
    EXPECT_EQ(boot_param_error(p, 0, true), code) << "an emulator image too";
  }
  {
    Params p = with_slot1();
    p.profile[0].value[field("carlike.curv_k")] = std::nan("");
    EXPECT_EQ(profile_error(p, false), profile_subcode(1, static_cast<std::uint8_t>(field("carlike.curv_k"))));
  }
  {
    Params p = with_slot1();
    p.profile[0].value[field("scaling.sigma")] = 2.0;
    p.profile[0].value[field("scaling.phi")] = 1.5;  // 3 > sp_max 2
    const std::uint16_t code = profile_error(p, false);
    EXPECT_EQ(code, profile_subcode(1, kProfileReasonScales + 3));
    EXPECT_STREQ(describe_param_subcode(code).c_str(), "profile 1: sigma x phi outside the envelope (CONTROL_SPEC 8)");
  }
  {
    Params p = default_params();
    p.scaling.sigma = 2.0;
    p.scaling.phi = 2.0;  // profile 0's own scales
    EXPECT_EQ(boot_param_error(p, 0, false), profile_subcode(0, kProfileReasonScales + 3));
  }
}

TEST(Profiles, ACellImageHoldsEveryProfileToTheEnvelope) {
  Params p = with_slot1();
  p.profile[0].value[field("unicycle.K_lm")] = 1200.0;  // schema allows 5000, the envelope 1000
  p.profile[0].value[field("unicycle.B_lm")] = 40.0;
  EXPECT_EQ(profile_error(p, false), 0) << "not an envelope matter for an emulator image";
  const std::uint16_t code = profile_error(p, true);
  EXPECT_EQ(code, profile_subcode(1, static_cast<std::uint8_t>(kProfileReasonEnvelope + field("unicycle.K_lm"))));
  EXPECT_EQ(boot_param_error(p, 0, false), code);
  EXPECT_STREQ(describe_param_subcode(code).c_str(),
               "profile 1: outside the safety envelope (cell image) at unicycle.K_lm");
  // A damping rule: a stiff wall with too little damping.
  Params q = with_slot1();
  q.profile[0].value[field("unicycle.K_lm")] = 900.0;
  q.profile[0].value[field("unicycle.B_lm")] = 1.0;
  EXPECT_EQ(profile_error(q, true),
            profile_subcode(1, static_cast<std::uint8_t>(kProfileReasonEnvelope + field("unicycle.B_lm"))));
  // The core boots into FAULT(PARAM_INVALID) with that sub-code.
  Rig r(p);
  r.step();
  EXPECT_EQ(r.last.status.state, State::kFault);
  EXPECT_EQ(r.last.status.fault, FaultCode::kParamInvalid);
  EXPECT_EQ(r.last.status.fault_sub, code);
}

TEST(Profiles, AProfileIsSelectedInIdleOnlyAndTheLawsRunOnIt) {
  const Params img = shipped();
  Rig r(img);
  r.step();
  EXPECT_EQ(r.last.status.profile, 0);
  EXPECT_EQ(r.core().scales().sigma, 1.0);
  r.request(RequestKind::kProfile);
  r.pending_request().arg = 2;
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kProfileSelected);
  EXPECT_EQ(r.last.status.profile, 2);
  EXPECT_EQ(r.core().params().unicycle.K_lm, 300.0);
  EXPECT_EQ(r.core().image().unicycle.K_lm, 500.0) << "the image is kept";
  // An index the image does not hold.
  r.request(RequestKind::kProfile);
  r.pending_request().arg = 3;
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kRefusedNoProfile);
  EXPECT_EQ(r.last.status.profile, 2);
  r.request(RequestKind::kProfile);
  r.pending_request().arg = 1;
  r.step();
  EXPECT_EQ(r.last.status.profile, 1);
  EXPECT_EQ(r.core().scales().sigma, 0.75);
  EXPECT_EQ(r.core().scales().phi, 1.5);
  // Engaged: refused, nothing changes (CONTROL_SPEC 8: scales change only in IDLE).
  ASSERT_TRUE(r.go_active(Mode::kT));
  r.request(RequestKind::kProfile);
  r.pending_request().arg = 0;
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kRefusedNotIdle);
  EXPECT_EQ(r.last.status.profile, 1);
  EXPECT_EQ(r.core().scales().sigma, 0.75);
  // The law runs at sigma 0.75: 1 cm of master travel is 7.5 mm of desired slave travel.
  const double x0 = r.last.trace.p_sd(0);
  for (int i = 0; i < 100; ++i) {  // 0.1 m/s
    r.master.pose(0) += 0.0001;
    r.step();
  }
  ASSERT_EQ(r.last.status.state, State::kActive);
  EXPECT_NEAR(r.last.trace.p_sd(0) - x0, 0.0075, 1e-9);
  // Back in IDLE, profile 0 restores the image's own values.
  r.request(RequestKind::kDisengage);
  ASSERT_TRUE(r.run_until_state(State::kIdle));
  r.request(RequestKind::kProfile);
  r.pending_request().arg = 0;
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kProfileSelected);
  EXPECT_EQ(r.core().params().unicycle.K_lm, 500.0);
  EXPECT_EQ(r.core().scales().sigma, 1.0);
}

TEST(Profiles, TheUnicycleWallOnTheMasterFollowsTheProfilesStiffness) {
  // The master pushed 5 mm sideways off its line in U: the wall's force is
  // K_lm x 5 mm (the handle still), 2.5 N at the default 500 N/m, 1.5 N in expert.
  const Params img = shipped();
  double force[2] = {0.0, 0.0};
  for (int k = 0; k < 2; ++k) {
    Rig r(img);
    r.step();
    if (k == 1) {
      r.request(RequestKind::kProfile);
      r.pending_request().arg = 2;
      r.step();
      ASSERT_EQ(r.last.status.profile, 2);
    }
    ASSERT_TRUE(r.go_active(Mode::kU));
    r.run(20);
    for (int i = 0; i < 50; ++i) {  // 0.1 m/s, then still
      r.master.pose(1) += 0.0001;
      r.step();
    }
    r.run(5);
    ASSERT_EQ(r.last.status.state, State::kActive);
    force[k] = std::abs(r.last.master.wrench(1));
  }
  EXPECT_NEAR(force[0], 500.0 * 0.005, 0.05);
  EXPECT_NEAR(force[1], 300.0 * 0.005, 0.05);
}

}  // namespace
}  // namespace cutbox
