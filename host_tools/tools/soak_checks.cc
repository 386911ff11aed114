#include <algorithm>
#include <cmath>
#include <cstdio>

#include "tools/soak_rig.h"

namespace cutbox::soak {

void Soak::check(const Outputs& out) {
  const Params::Limits& lim = params_.limits;
  const Status& st = out.status;
  const bool running = st.state == State::kEngage || st.state == State::kActive;
  const double nominal = static_cast<double>(params_.loop.period_us) * 1e-6;
  double dt = nominal;
  if (have_prev_) {
    const double raw = now_us_ > prev_now_ ? static_cast<double>(now_us_ - prev_now_) * 1e-6 : 0.0;
    dt = std::clamp(raw, params_.loop.dt_min_factor * nominal, params_.loop.dt_max_factor * nominal);
  }
  for (int dev = 0; dev < 2; ++dev) {
    const DeviceCommand& c = dev == 0 ? out.master : out.slave;
    const double f_max = dev == 0 ? lim.F_m_max_N : lim.F_s_max_N;
    const double m_max = dev == 0 ? lim.M_m_max_Nm : lim.M_s_max_Nm;
    const double f_rate = dev == 0 ? lim.F_m_rate_max_Nps : lim.F_s_rate_max_Nps;
    const double m_rate = dev == 0 ? lim.M_m_rate_max_Nmps : lim.M_s_rate_max_Nmps;
    if (!c.wrench.allFinite()) violation("output not finite");
    const double fn = c.wrench.head<3>().norm();
    const double mz = std::abs(c.wrench(3));
    if (fn > f_max * (1.0 + 1e-9)) violation("force over its limit", fn, f_max);
    if (mz > m_max * (1.0 + 1e-9)) violation("torque over its limit", mz, m_max);
    double& fmax = dev == 0 ? all_.master_f : all_.slave_f;
    double& mmax = dev == 0 ? all_.master_m : all_.slave_m;
    fmax = std::max(fmax, fn);
    mmax = std::max(mmax, mz);
    if (!running && (c.enable || c.wrench != Vec4::Zero())) violation("not zero / HOLD outside ENGAGE/ACTIVE");
    if (running) {
      const Vec4& prev = dev == 0 ? prev_master_ : prev_slave_;
      for (int i = 0; i < 4; ++i) {
        const double bound = (i == 3 ? m_rate : f_rate) * dt;
        if (std::abs(c.wrench(i) - prev(i)) > bound * (1.0 + 1e-9) + 1e-12) {
          violation("rate limit exceeded", std::abs(c.wrench(i) - prev(i)), bound);
        }
      }
    }
  }
  if (st.fault != FaultCode::kNone && !(slave_on_ == false && st.fault == FaultCode::kSlaveTimeout)) {
    if (st.fault != last_fault_) violation("unexpected fault", static_cast<double>(st.fault), st.fault_sub);
  }
  last_fault_ = st.fault;
  if (st.e2e_bad_total != 0 && !e2e_reported_) {
    e2e_reported_ = true;
    violation("E2E errors on a clean bus", st.e2e_bad_total);
  }
  if (st.missed_deadlines != 0 && !missed_reported_) {
    missed_reported_ = true;
    violation("missed deadlines in simulated time", st.missed_deadlines);
  }
  if (st.cycle != static_cast<std::uint32_t>(t_.cycles + 1U)) {
    violation("cycle counter", st.cycle, static_cast<double>(t_.cycles + 1U));
  }
  // Internal state.
  const LawTrace& tr = out.trace;
  Maxima m;
  m.d_tot = std::abs(tr.d_tot);
  m.yaw_sd = std::abs(tr.p_sd(3));
  m.pivot = std::abs(tr.pivot);
  m.master_pos = (master_.sample().pose.head<3>() - kMasterStart.head<3>()).norm();
  m.slave_pos = (slave_.sample().pose.head<3>() - (have_rest_ ? rest_ : kSlaveStart).head<3>()).norm();
  m.slave_yaw = std::abs(slave_.sample().pose(3));
  m.master_age_us = st.master_age_us;
  m.slave_age_us = slave_on_ ? st.slave_age_us : 0;
  merge(all_, m);
  if (t_.cycles < total_ / 10) merge(first_, m);
  if (t_.cycles >= total_ - total_ / 10) merge(last_, m);
  if (m.d_tot > params_.faults.track_max_m) violation("d_tot beyond track_max_m", m.d_tot);
  if (!std::isfinite(m.yaw_sd) || !std::isfinite(m.pivot)) violation("desired yaw or pivot not finite");
  have_prev_ = true;
  prev_master_ = out.master.wrench;
  prev_slave_ = out.slave.wrench;
}

void Soak::merge(Maxima& a, const Maxima& b) {
  a.d_tot = std::max(a.d_tot, b.d_tot);
  a.yaw_sd = std::max(a.yaw_sd, b.yaw_sd);
  a.pivot = std::max(a.pivot, b.pivot);
  a.master_f = std::max(a.master_f, b.master_f);
  a.master_m = std::max(a.master_m, b.master_m);
  a.slave_f = std::max(a.slave_f, b.slave_f);
  a.slave_m = std::max(a.slave_m, b.slave_m);
  a.master_pos = std::max(a.master_pos, b.master_pos);
  a.slave_pos = std::max(a.slave_pos, b.slave_pos);
  a.slave_yaw = std::max(a.slave_yaw, b.slave_yaw);
  a.master_age_us = std::max(a.master_age_us, b.master_age_us);
  a.slave_age_us = std::max(a.slave_age_us, b.slave_age_us);
}

void Soak::row(const char* name, double all, double first, double last, double bound) {
  std::printf("  %-22s %12.6g %12.6g %12.6g %12.6g\n", name, all, first, last, bound);
  if (!(all <= bound)) violation(name, all, bound);
}

void Soak::report(int rounds, long n_alloc, double wall_s) {
  const BoxCounters& bc = box_.counters();
  const double sim_s = static_cast<double>(t_.cycles) * static_cast<double>(params_.loop.period_us) * 1e-6;
  std::printf("cutbox-soak: simulated %.3f h = %llu cycles in %.1f s wall: %.1f x real time, %.2f us/cycle\n",
              sim_s / 3600.0, static_cast<unsigned long long>(t_.cycles), wall_s, sim_s / wall_s,
              wall_s * 1e6 / static_cast<double>(t_.cycles));
  std::printf(
      "  rounds %d: engages %llu (ACTIVE cycles T %llu, U %llu, C %llu), disengages %llu, "
      "faults injected %llu (SLAVE_TIMEOUT, detected within %u cycles), resets %llu\n",
      rounds, static_cast<unsigned long long>(t_.engages), static_cast<unsigned long long>(t_.active_cycles_mode[1]),
      static_cast<unsigned long long>(t_.active_cycles_mode[2]),
      static_cast<unsigned long long>(t_.active_cycles_mode[3]), static_cast<unsigned long long>(t_.disengages),
      static_cast<unsigned long long>(t_.faults_injected), t_.max_detect_cycles,
      static_cast<unsigned long long>(t_.resets));
  std::printf("  cycles per state: BOOT %llu IDLE %llu ENGAGE %llu ACTIVE %llu FAULT %llu\n",
              static_cast<unsigned long long>(t_.state_cycles[0]), static_cast<unsigned long long>(t_.state_cycles[1]),
              static_cast<unsigned long long>(t_.state_cycles[2]), static_cast<unsigned long long>(t_.state_cycles[3]),
              static_cast<unsigned long long>(t_.state_cycles[4]));
  if (counted()) {
    std::printf("  allocations after start-up: %ld\n", n_alloc);
  } else {
    std::printf("  allocations after start-up: not counted (sanitizer build)\n");
  }
  std::printf(
      "  output maxima: master |f| %.4g N (limit %.4g), |mz| %.4g Nm (limit %.4g); slave |f| %.4g N "
      "(limit %.4g), |mz| %.4g Nm (limit %.4g)\n",
      all_.master_f, params_.limits.F_m_max_N, all_.master_m, params_.limits.M_m_max_Nm, all_.slave_f,
      params_.limits.F_s_max_N, all_.slave_m, params_.limits.M_s_max_Nm);
  // Bounds that do not depend on the duration: what a bounded state must
  // stay within however long the run (the hand's excursion is at most
  // kAmpX in x, kAmpY in y and kAmpYaw in yaw; margins for the dynamics).
  std::printf("  internal state maxima        whole run  first tenth   last tenth        bound\n");
  row("|d_tot| [m]", all_.d_tot, first_.d_tot, last_.d_tot, params_.faults.track_max_m);
  row("|desired yaw| [rad]", all_.yaw_sd, first_.yaw_sd, last_.yaw_sd, kAmpYaw + 0.05);
  row("|pivot| [rad]", all_.pivot, first_.pivot, last_.pivot, M_PI);
  row("master excursion [m]", all_.master_pos, first_.master_pos, last_.master_pos, kAmpX + kAmpY + 0.01);
  row("slave excursion* [m]", all_.slave_pos, first_.slave_pos, last_.slave_pos, kAmpX + kAmpY + 0.01);
  row("|slave yaw| [rad]", all_.slave_yaw, first_.slave_yaw, last_.slave_yaw, kAmpYaw + 0.05);
  row("rest step slave [m]", rest_step_, rest_step_, rest_step_, 0.002);
  row("rest step yaw [rad]", rest_step_yaw_, rest_step_yaw_, rest_step_yaw_, 0.01);
  std::printf("  (* from the round's rest pose) rest offset from the start, not bounded by design: %.3g m, %.3g rad\n",
              rest_offset_, rest_offset_yaw_);
  std::printf("  input age max: master %u us, slave %u us (slave silence excluded)\n", all_.master_age_us,
              all_.slave_age_us);
  std::printf("  status: cycle %u, e2e_bad_total %u, missed_deadlines %u, mode_change_ignored %u\n", status_.cycle,
              status_.e2e_bad_total, status_.missed_deadlines, status_.mode_change_ignored);
  std::printf(
      "  box counters: rx MASTER_STATE %u SLAVE_STATE %u OPERATOR_CMD %u, rx_bad %u/%u, rx_stale %u/%u, "
      "rx_unknown %u, rx_dropped %u, tx MASTER_CMD %u\n",
      bc.rx[2], bc.rx[3], bc.rx[4], bc.rx_bad[2], bc.rx_bad[3], bc.rx_stale[2], bc.rx_stale[3], bc.rx_unknown,
      bc.rx_dropped, bc.tx[0]);
  const sim::NodeCounters& mc = master_.counters();
  const sim::NodeCounters& sc = slave_.counters();
  std::printf(
      "  node counters: master rx_valid %u rx_bad %u tx_dropped %u watchdog_trips %u; slave rx_valid %u "
      "rx_bad %u tx_dropped %u watchdog_trips %u\n",
      mc.rx_valid, mc.rx_bad, mc.tx_dropped, mc.watchdog_trips, sc.rx_valid, sc.rx_bad, sc.tx_dropped,
      sc.watchdog_trips);
  // The slave node sees one counter jump in the commands after each silence
  // (it missed them; the contract resynchronises on it): that is expected.
  if (bc.rx_bad[2] + bc.rx_bad[3] + bc.rx_dropped + mc.rx_bad + mc.tx_dropped + sc.tx_dropped != 0 ||
      sc.rx_bad > t_.faults_injected) {
    violation("bad or dropped frames on a clean bus");
  }
  if (n_alloc != 0) {
    std::printf("cutbox-soak: FAIL: %ld allocations after start-up\n", n_alloc);
  }
  std::printf("cutbox-soak: %s: %llu violation(s)\n", t_.violations == 0 && n_alloc == 0 ? "PASS" : "FAIL",
              static_cast<unsigned long long>(t_.violations));
}

}  // namespace cutbox::soak
