// What the law tests share: a LawInput from its five parts and a per-component
// comparison of Vec4 values that names the component.
#pragma once

#include <gtest/gtest.h>

#include "cutbox/law.h"

namespace cutbox::test {

inline constexpr double kLawTol = 1e-12;

inline void expect_vec(const Vec4& got, const Vec4& want, double tol = kLawTol) {
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(got(i), want(i), tol) << "component " << i << " got " << got.transpose() << " want "
                                      << want.transpose();
  }
}

inline LawInput make_in(const Vec4& p_m, const Vec4& v_m, const Vec4& p_s, const Vec4& v_s,
                        const Vec4& tau_e = Vec4::Zero()) {
  LawInput in;
  in.p_m = p_m;
  in.v_m = v_m;
  in.p_s = p_s;
  in.v_s = v_s;
  in.tau_e = tau_e;
  return in;
}

}  // namespace cutbox::test
