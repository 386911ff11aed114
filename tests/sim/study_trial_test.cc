// The simulated experiment (docs/trial.md): the models file and its loader, the
// study shapes, the subject draw and operator determinism, and whole trials
// through Box::step() in simulated time (each mode completes the line; the
// same spec gives the same frames). The CLI (exit codes, replay bit-exactness
// through the binaries) is tests/tools/cutbox_trial_test.py.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <new>
#include <set>
#include <sstream>
#include <string>

#include "plant/study_operator.h"
#include "plant/study_shapes.h"
#include "study/candump.h"
#include "study/model_config.h"
#include "study/trial_runner.h"

namespace cutbox {
namespace {

using plant::StudyShape;
using plant::Vec2;

std::string models_path() { return std::string(CUTBOX_SOURCE_DIR) + "/config/models.toml"; }

std::string models_text() {
  std::ifstream in(models_path());
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// The text with the line starting with `prefix` replaced by `repl` (or removed).
std::string edit_line(const std::string& text, const std::string& prefix, const std::string& repl) {
  std::istringstream in(text);
  std::string out;
  std::string line;
  bool done = false;
  while (std::getline(in, line)) {
    if (!done && line.rfind(prefix, 0) == 0) {
      done = true;
      if (!repl.empty()) {
        out += repl + "\n";
      }
      continue;
    }
    out += line + "\n";
  }
  EXPECT_TRUE(done) << prefix;
  return out;
}

bool any_error_has(const study::ModelLoad& l, const std::string& a, const std::string& b = "") {
  for (const std::string& e : l.errors) {
    if (e.find(a) != std::string::npos && e.find(b) != std::string::npos) {
      return true;
    }
  }
  return false;
}

// ----------------------------------------------------------------- models file

TEST(ModelsFile, LoadsAndEveryEntryHasAUnitSourceAndFlag) {
  const study::ModelLoad l = study::load_models(models_path());
  ASSERT_TRUE(l.ok()) << l.errors.front();
  study::ModelConfig probe;
  EXPECT_EQ(l.entries.size(), study::model_entries(&probe).size());
  int sens = 0;
  for (const study::LoadedEntry& e : l.entries) {
    EXPECT_FALSE(e.source.empty()) << e.key;
    EXPECT_TRUE(std::isfinite(e.value)) << e.key;
    sens += e.sensitivity ? 1 : 0;
  }
  EXPECT_GE(sens, 6);
  EXPECT_LE(sens, 8);
}

/// Every double of a struct is either a key of the table or derived: the file,
/// not the header, is the source of every value. Counts the table's fields
/// inside each struct against the struct's size in doubles.
TEST(ModelsFile, TheTableCoversEveryFieldOfThePlantStructs) {
  // Construct a ModelConfig over memory pre-filled with a byte pattern: the
  // constructor writes every field, padding keeps the pattern. The 8-byte
  // slots still holding it are padding; every other slot is a field, which
  // must be a key of the table or one of the three derived clay fields.
  alignas(study::ModelConfig) unsigned char raw[sizeof(study::ModelConfig)];
  std::memset(raw, 0xA5, sizeof raw);
  auto* cfg_p = new (raw) study::ModelConfig;  // default-initialised: padding untouched
  study::ModelConfig& cfg = *cfg_p;
  const auto entries = study::model_entries(&cfg);
  auto fields_of = [](const void* base, std::size_t size) {
    std::size_t n = 0;
    const auto* b = static_cast<const unsigned char*>(base);
    for (std::size_t off = 0; off + 8 <= size; off += 8) {
      bool pattern = true;
      for (std::size_t i = 0; i < 8; ++i) {
        pattern = pattern && b[off + i] == 0xA5;
      }
      n += pattern ? 0U : 1U;
    }
    return n;
  };
  auto inside = [&](const void* base, std::size_t size) {
    std::size_t n = 0;
    for (const study::ModelEntry& e : entries) {
      const auto* p = reinterpret_cast<const unsigned char*>(e.field);
      const auto* b = static_cast<const unsigned char*>(base);
      n += (p >= b && p < b + size) ? 1U : 0U;
    }
    return n;
  };
  EXPECT_EQ(inside(&cfg.master, sizeof cfg.master), fields_of(&cfg.master, sizeof cfg.master));
  EXPECT_EQ(inside(&cfg.slave, sizeof cfg.slave), fields_of(&cfg.slave, sizeof cfg.slave));
  // Three clay fields are derived (c_yaw, m_yaw_yield, w_eps).
  EXPECT_EQ(inside(&cfg.clay, sizeof cfg.clay) + 3U, fields_of(&cfg.clay, sizeof cfg.clay));
  EXPECT_EQ(inside(&cfg.population, sizeof cfg.population), fields_of(&cfg.population, sizeof cfg.population));
  EXPECT_GE(fields_of(&cfg.slave, sizeof cfg.slave), 17U);
  std::set<const double*> distinct;
  std::set<std::string> keys;
  for (const study::ModelEntry& e : entries) {
    distinct.insert(e.field);
    keys.insert(e.key);
  }
  EXPECT_EQ(distinct.size(), entries.size());
  EXPECT_EQ(keys.size(), entries.size());
  cfg_p->~ModelConfig();
}

TEST(ModelsFile, LoadedValuesReachTheStructsAndTheDerivedYawTerms) {
  const std::string text =
      edit_line(models_text(), "c_lat_Ns_per_m2 =",
                R"(c_lat_Ns_per_m2 = { value = 30000.0, unit = "Ns/m^2", source = "test", sensitivity = true })");
  const study::ModelLoad l = study::parse_models(text, "t.toml");
  ASSERT_TRUE(l.ok());
  EXPECT_EQ(l.config.clay.c_lat_Ns_per_m2, 30000.0);
  const double L = l.config.clay.blade_length_m;
  EXPECT_DOUBLE_EQ(l.config.clay.c_yaw_Nms_per_rad_m, 30000.0 * L * L / 3.0);
  EXPECT_DOUBLE_EQ(l.config.clay.m_yaw_yield_Nm_per_m, l.config.clay.c_lat_yield_N_per_m * L / 2.0);
}

TEST(ModelsFile, ErrorsNameTheKey) {
  const std::string base = models_text();
  {
    const auto l = study::parse_models(edit_line(base, "c_fwd_N_per_m =", ""), "t.toml");
    EXPECT_TRUE(any_error_has(l, "clay.c_fwd_N_per_m", "missing"));
  }
  {
    const auto l = study::parse_models(
        base + "\n[slave2]\nx = { value = 1.0, unit = \"m\", source = \"s\", sensitivity = false }\n", "t.toml");
    EXPECT_TRUE(any_error_has(l, "slave2.x", "unknown"));
  }
  {
    const auto l =
        study::parse_models(edit_line(base, "size_x_m =",
                                      "size_x_m = { value = 0.25, unit = \"m\", source = \"s\", sensitivity = false }\n"
                                      "size_z_m = { value = 0.25, unit = \"m\", source = \"s\", sensitivity = false }"),
                            "t.toml");
    EXPECT_TRUE(any_error_has(l, "clay.size_z_m", "unknown key"));
  }
  {
    const auto l = study::parse_models(
        edit_line(base,
                  "mass_x_kg =", R"(mass_x_kg = { value = "heavy", unit = "kg", source = "s", sensitivity = false })"),
        "t.toml");
    EXPECT_TRUE(any_error_has(l, "master.mass_x_kg", "must be a number"));
  }
  {
    const auto l = study::parse_models(
        edit_line(base,
                  "mass_x_kg =", R"(mass_x_kg = { value = 0.0, unit = "kg", source = "s", sensitivity = false })"),
        "t.toml");
    EXPECT_TRUE(any_error_has(l, "master.mass_x_kg", "> 0"));
  }
  {
    const auto l = study::parse_models(
        edit_line(base,
                  "mass_x_kg =", R"(mass_x_kg = { value = 0.35, unit = "g", source = "s", sensitivity = false })"),
        "t.toml");
    EXPECT_TRUE(any_error_has(l, "master.mass_x_kg", "unit"));
  }
  {
    const auto l = study::parse_models(
        edit_line(base, "mass_x_kg =", R"(mass_x_kg = { value = 0.35, unit = "kg", source = "s", sensitivity = 1 })"),
        "t.toml");
    EXPECT_TRUE(any_error_has(l, "master.mass_x_kg", "sensitivity"));
  }
  {
    const auto l = study::parse_models("[clay\n", "t.toml");
    EXPECT_TRUE(any_error_has(l, "t.toml", "syntax"));
  }
}

TEST(ModelsFile, OverridesCheckKeyAndRule) {
  study::ModelLoad l = study::load_models(models_path());
  ASSERT_TRUE(l.ok());
  std::string err;
  EXPECT_TRUE(study::apply_override(&l, "clay.c_lat_Ns_per_m2=12500", &err)) << err;
  EXPECT_EQ(l.config.clay.c_lat_Ns_per_m2, 12500.0);
  EXPECT_DOUBLE_EQ(l.config.clay.c_yaw_Nms_per_rad_m,
                   12500.0 * l.config.clay.blade_length_m * l.config.clay.blade_length_m / 3.0);
  EXPECT_FALSE(study::apply_override(&l, "clay.nope=1", &err));
  EXPECT_NE(err.find("clay.nope"), std::string::npos);
  EXPECT_FALSE(study::apply_override(&l, "master.mass_x_kg=-1", &err));
  EXPECT_NE(err.find("master.mass_x_kg"), std::string::npos);
  EXPECT_FALSE(study::apply_override(&l, "master.mass_x_kg=abc", &err));
  EXPECT_FALSE(study::apply_override(&l, "master.mass_x_kg", &err));
}

// ----------------------------------------------------------------- clay: the swept blade

TEST(ClaySweptBlade, ReducesToTheLumpedTermsAndYawInPlacePushesSideways) {
  plant::ClayParams lumped;
  plant::ClayParams swept = lumped;
  swept.yaw_sweep = 1.0;
  const plant::Clay a(lumped);
  const plant::Clay b(swept);
  const Vec4 pose(0.0, 0.0, -0.008, 0.3);
  // Pure translation (sideways and forward): the same force; the lateral
  // pressure's resultant acts at mid-blade, L/2 behind the tip, so the swept
  // blade also has the torque -f_l L / 2 about the tip (none in the lumped model).
  const Vec3 l = l_dir(0.3);
  const Vec3 u = u_dir(0.3);
  for (const double vl : {-0.02, -0.001, 0.0005, 0.01}) {
    const Vec3 v = vl * l + 0.01 * u;
    const Vec4 vel(v(0), v(1), v(2), 0.0);
    const Vec4 wa = a.wrench(pose, vel);
    const Vec4 wb = b.wrench(pose, vel);
    EXPECT_LT((wa.head<3>() - wb.head<3>()).norm(), 1e-9 * (1.0 + wa.norm())) << vl;
    EXPECT_NEAR(wa(3), 0.0, 1e-12);
    EXPECT_NEAR(wb(3), -wb.head<3>().dot(l) * lumped.blade_length_m / 2.0, 1e-9) << vl;
  }
  // Pure yaw, fast (every blade point beyond the yield smoothing): the torque
  // is the lumped one within the midpoint rule's error; the lumped force is 0.
  const Vec4 yaw(0.0, 0.0, 0.0, 2.0);
  const Vec4 wa = a.wrench(pose, yaw);
  const Vec4 wb = b.wrench(pose, yaw);
  EXPECT_NEAR(wb(3), wa(3), 0.03 * std::abs(wa(3)));
  EXPECT_NEAR(wa.head<3>().dot(l), 0.0, 1e-12);
  // Yawing CCW (w > 0) moves the blade's body (behind the tip) toward -l: the
  // clay pushes it back toward +l, with at least the viscous net force
  // c_lat d L w / 2 (plus the yield part).
  const double d = 0.008;
  const double L = swept.blade_length_m;
  const double f_lat = wb.head<3>().dot(l);
  EXPECT_GT(f_lat, swept.c_lat_Ns_per_m2 * d * L * 2.0 / 2.0);
  EXPECT_LT(f_lat, swept.c_lat_Ns_per_m2 * d * L * 2.0 / 2.0 + swept.c_lat_yield_N_per_m * d * 1.001);
  // Half way: half of the difference.
  plant::ClayParams half = swept;
  half.yaw_sweep = 0.5;
  EXPECT_NEAR(plant::Clay(half).wrench(pose, yaw).head<3>().dot(l), 0.5 * f_lat, 1e-9);
}

// ----------------------------------------------------------------- shapes

TEST(StudyShapes, BuiltInShapesFitTheSlab) {
  for (const char c : {'L', 'B', 'S'}) {
    StudyShape s;
    ASSERT_TRUE(plant::make_study_shape(c, &s));
    EXPECT_GT(s.length_m(), 0.14) << c;
    EXPECT_LT(s.length_m(), 0.19) << c;
    for (std::size_t i = 0; i < s.size(); ++i) {
      EXPECT_LE(std::abs(s.vertex(i)(0)), 0.125 - 0.03) << c;
      EXPECT_LE(std::abs(s.vertex(i)(1)), 0.085 - 0.03) << c;
    }
  }
  StudyShape l;
  plant::make_study_shape('L', &l);
  EXPECT_NEAR(l.length_m(), 0.16, 1e-12);
  EXPECT_NEAR(l.heading_at(0.05), 0.0, 1e-12);
  StudyShape b;
  plant::make_study_shape('B', &b);
  EXPECT_NEAR(b.heading_at(b.length_m()), kPi / 4.0, 1e-9);
  EXPECT_NEAR(b.length_m(), 0.08 + 0.04 * kPi / 4.0 + 0.04, 1e-4);  // chords of the arc
  EXPECT_FALSE(plant::make_study_shape('Q', &b));
}

TEST(StudyShapes, ProjectionIsOnSegmentsAndLocalSearchStaysOnItsLobe) {
  StudyShape s;
  s.add(0.0, 0.0);
  s.add(0.1, 0.0);
  double d = 0.0;
  EXPECT_NEAR(s.project(Vec2(0.0437, 0.001), &d), 0.0437, 1e-12);
  EXPECT_NEAR(d, 0.001, 1e-12);
  EXPECT_NEAR(s.project(Vec2(0.2, 0.0), &d), 0.1, 1e-12);
  EXPECT_NEAR(s.point_ext(0.12)(0), 0.12, 1e-12);
  // A hairpin: the global projection jumps to the other leg, the local one does not.
  StudyShape h;
  h.add(0.0, 0.0);
  h.add(0.1, 0.0);
  h.add(0.1, 0.004);
  h.add(0.0, 0.004);
  const Vec2 p(0.05, 0.0025);  // nearer the return leg
  EXPECT_GT(h.project(p), 0.1);
  EXPECT_NEAR(h.project_local(p, 0.045, 0.01, 0.03), 0.05, 1e-12);
}

TEST(StudyShapes, CsvRulesFollowTheAnalysis) {
  const std::string dir = ::testing::TempDir();
  const std::string mm = dir + "/shape_mm.csv";
  {
    std::ofstream f(mm);
    f << "# a comment\nid,x_mm,y_mm\n\n1,0,0\n2,100,0\n2,100,0\n3,100,50\n";
  }
  StudyShape s;
  std::string err;
  ASSERT_TRUE(plant::load_study_shape_csv(mm, &s, &err)) << err;
  EXPECT_EQ(s.size(), 3U);  // the duplicate vertex is dropped
  EXPECT_NEAR(s.length_m(), 0.15, 1e-12);
  const std::string out = dir + "/shape_out.csv";
  ASSERT_TRUE(plant::write_study_shape_csv(out, s));
  StudyShape back;
  ASSERT_TRUE(plant::load_study_shape_csv(out, &back, &err)) << err;
  EXPECT_EQ(back.size(), 3U);
  EXPECT_NEAR(back.vertex(2)(1), 0.05, 1e-12);
  const std::string bad = dir + "/shape_bad.csv";
  {
    std::ofstream f(bad);
    f << "x,y\n0,0\n1,1\n";
  }
  EXPECT_FALSE(plant::load_study_shape_csv(bad, &s, &err));
  EXPECT_NE(err.find("header"), std::string::npos);
  {
    std::ofstream f(bad);
    f << "x_m,y_m\n0,0\n";
  }
  EXPECT_FALSE(plant::load_study_shape_csv(bad, &s, &err));
  EXPECT_NE(err.find("at least 2"), std::string::npos);
  {
    std::ofstream f(bad);
    f << "x_m,y_m\n0,0\n1,zz\n";
  }
  EXPECT_FALSE(plant::load_study_shape_csv(bad, &s, &err));
  EXPECT_NE(err.find("line 3"), std::string::npos);
  EXPECT_FALSE(plant::load_study_shape_csv(dir + "/does_not_exist.csv", &s, &err));
}

// ----------------------------------------------------------------- subjects and operator

TEST(StudySubjects, SameSeedAndSubjectSameParametersOthersDiffer) {
  const plant::PopulationParams pop = study::load_models(models_path()).config.population;
  const plant::SubjectParams a = plant::draw_subject(pop, 7, 3);
  const plant::SubjectParams b = plant::draw_subject(pop, 7, 3);
  const plant::SubjectParams c = plant::draw_subject(pop, 7, 4);
  const plant::SubjectParams d = plant::draw_subject(pop, 8, 3);
  EXPECT_EQ(a.delay_s, b.delay_s);
  EXPECT_EQ(a.speed_mps, b.speed_mps);
  EXPECT_EQ(a.spring_comp, b.spring_comp);
  EXPECT_NE(a.delay_s, c.delay_s);
  EXPECT_NE(a.delay_s, d.delay_s);
  for (std::uint64_t k = 1; k <= 200; ++k) {
    const plant::SubjectParams s = plant::draw_subject(pop, 1, k);
    EXPECT_GE(s.delay_s, 0.1);
    EXPECT_LE(s.delay_s, 0.2);
    EXPECT_GE(s.tremor_hz, 8.0);
    EXPECT_LE(s.tremor_hz, 12.0);
    EXPECT_LE(std::abs(s.speed_mps - pop.speed_mean_mps), 2.0 * pop.speed_sd_mps + 1e-15);
  }
}

TEST(StudyOperatorModel, DeterministicAndSeesTheTipOnlyAfterItsDelay) {
  const study::ModelConfig cfg = study::load_models(models_path()).config;
  StudyShape shape;
  plant::make_study_shape('S', &shape);
  plant::SubjectParams sub = plant::draw_subject(cfg.population, 1, 1);
  sub.delay_s = 0.15;
  auto run = [&](std::uint64_t phase_seed) {
    plant::StudyOperator op(sub, cfg.population, plant::StudyMode::kT, plant::CLawKnowledge{}, &shape, cfg.master.mass,
                            phase_seed);
    Vec4 pm(0.0, 0.0, 0.03, 0.0);
    std::vector<double> trace;
    for (int k = 0; k < 2000; ++k) {
      const double t = 1e-3 * k;
      // The "slave" follows the handle 1:1 with a fixed offset (a perfect robot).
      op.observe(t, Vec4(pm(0) - 0.08, pm(1), pm(2) - 0.035, pm(3)));
      if (k == 200) {
        op.start(t, pm, 0.0);
      }
      if (k == 200) {
        Vec4 p_seen;
        EXPECT_TRUE(op.perceived(t, &p_seen));
      }
      const Vec4 f = op.step_hand_wrench(t, pm, Vec4::Zero());
      pm += 1e-5 * f;  // a crude admittance: the handle yields to the hand
      trace.push_back(f(0));
      trace.push_back(f(1));
      trace.push_back(f(2));
      trace.push_back(f(3));
    }
    return trace;
  };
  const std::vector<double> a = run(11);
  const std::vector<double> b = run(11);
  const std::vector<double> c = run(12);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);  // another trial of the same subject: other tremor/drift phases

  plant::StudyOperator op(sub, cfg.population, plant::StudyMode::kU, plant::CLawKnowledge{}, &shape, cfg.master.mass,
                          1);
  op.observe(0.0, Vec4(1.0, 2.0, 3.0, 0.5));
  op.observe(0.1, Vec4(4.0, 5.0, 6.0, 0.5));
  Vec4 seen;
  EXPECT_FALSE(op.perceived(0.149, &seen));
  ASSERT_TRUE(op.perceived(0.15, &seen));
  EXPECT_EQ(seen(0), 1.0);
  ASSERT_TRUE(op.perceived(0.2499, &seen));
  EXPECT_EQ(seen(0), 1.0);
  ASSERT_TRUE(op.perceived(0.25, &seen));
  EXPECT_EQ(seen(0), 4.0);
}

// ----------------------------------------------------------------- trials

study::TrialSpec line_spec(plant::StudyMode mode) {
  study::TrialSpec spec;
  const study::ModelLoad l = study::load_models(models_path());
  EXPECT_TRUE(l.ok());
  spec.models = l.config;
  spec.mode = mode;
  plant::make_study_shape('L', &spec.shape);
  spec.subject = plant::draw_subject(l.config.population, 1, 1);
  spec.phase_seed = 42;
  spec.timeout_s = 60.0;
  return spec;
}

class EachStudyMode : public ::testing::TestWithParam<plant::StudyMode> {};

TEST_P(EachStudyMode, CompletesTheLineInContactWithoutAFault) {
  const study::TrialSpec spec = line_spec(GetParam());
  double max_depth = 0.0;
  double max_dist = 0.0;
  double last_t = 0.0;
  bool all_active_after_contact = true;
  bool contact_seen = false;
  const study::TrialResult r = study::run_trial(spec, {}, [&](const study::CycleRow& row) {
    if (row.in_contact) {
      contact_seen = true;
      max_depth = std::max(max_depth, -row.ps(2));
      max_dist = std::max(max_dist, row.dist_m);
    }
    if (contact_seen && row.state != State::kActive) {
      all_active_after_contact = false;
    }
    last_t = row.t_s;
  });
  EXPECT_EQ(r.outcome, study::Outcome::kCompleted) << r.note << " fault " << static_cast<int>(r.fault);
  EXPECT_TRUE(r.contact);
  EXPECT_TRUE(all_active_after_contact);
  EXPECT_NEAR(r.completion_time_s, last_t - r.t_first_contact_s, 1e-9);
  // A 16 cm line at about 1 cm/s, a few mm deep, within a few mm of the line.
  EXPECT_GT(r.completion_time_s, 5.0);
  EXPECT_LT(r.completion_time_s, 50.0);
  EXPECT_GT(max_depth, 0.5 * spec.subject.depth_m);
  EXPECT_LT(max_depth, 2.0 * spec.subject.depth_m);
  EXPECT_LT(max_dist, 0.005);
}

INSTANTIATE_TEST_SUITE_P(Modes, EachStudyMode,
                         ::testing::Values(plant::StudyMode::kT, plant::StudyMode::kU, plant::StudyMode::kC),
                         [](const ::testing::TestParamInfo<plant::StudyMode>& p) {
                           return std::string(1, "TUC"[static_cast<int>(p.param)]);
                         });

TEST(StudyTrial, SameSpecGivesTheSameFramesAnotherSubjectDoesNot) {
  auto frames_of = [](const study::TrialSpec& spec) {
    std::string log;
    study::run_trial(spec, [&](const proto::CanFrame& f) { study::append_candump_line(&log, f); }, {});
    return log;
  };
  study::TrialSpec spec = line_spec(plant::StudyMode::kC);
  spec.timeout_s = 4.0;  // engage and the first seconds of the cut are enough
  const std::string a = frames_of(spec);
  const std::string b = frames_of(spec);
  EXPECT_GT(a.size(), 100000U);
  EXPECT_EQ(a, b);
  spec.subject = plant::draw_subject(spec.models.population, 1, 2);
  EXPECT_NE(a, frames_of(spec));
}

TEST(StudyCandump, LinesRoundTripAndMalformedOnesAreRefused) {
  proto::CanFrame f;
  f.id = 0x111;
  f.len = 12;
  f.iface = 1;
  f.timestamp_us = 12345678901ULL;
  for (std::size_t i = 0; i < f.len; ++i) {
    f.data[i] = static_cast<std::uint8_t>(0x10 * i + 3);
  }
  std::string line;
  study::append_candump_line(&line, f);
  EXPECT_EQ(line, "(0000012345.678901) vcan1 111##103132333435363738393A3B3\n");
  proto::CanFrame g;
  std::string why;
  ASSERT_TRUE(study::parse_candump_line(line.substr(0, line.size() - 1), &g, &why)) << why;
  EXPECT_EQ(g.id, f.id);
  EXPECT_EQ(g.len, f.len);
  EXPECT_EQ(g.iface, f.iface);
  EXPECT_EQ(g.timestamp_us, f.timestamp_us);
  EXPECT_TRUE(g.fd);
  EXPECT_TRUE(g.brs);
  EXPECT_EQ(g.data, f.data);
  for (const char* bad : {"(1.000000) vcan0 111##", "1.000000 vcan0 111##100", "(1.000000) eth0 111##100",
                          "(1.000000) vcan0 1111##100", "(1.0) vcan0 111##100", "(1.000000) vcan0 111##1ABC",
                          "(1.000000) vcan0 111##10000000000000000000000",  // 11 bytes: no FD length
                          "(1.000000) vcan0 111#R"}) {
    EXPECT_FALSE(study::parse_candump_line(bad, &g, &why)) << bad;
    EXPECT_FALSE(why.empty()) << bad;
  }
  EXPECT_FALSE(study::parse_candump_line("", &g, &why));
  EXPECT_TRUE(why.empty());
  EXPECT_FALSE(study::parse_candump_line("# comment", &g, &why));
  EXPECT_TRUE(why.empty());
}

}  // namespace
}  // namespace cutbox
