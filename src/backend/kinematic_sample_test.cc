// Ground truth: the kinematic annotator's words against what `demian sample` commanded.
//
// The sample generator writes, beside its LeRobot v3.0 dataset, meta/demian_script.jsonl: for
// every episode the controller's phases with the axis words of each commanded displacement and
// the gripper command changes. This test generates a small sample with the built binary, reads
// it back through Dataset::Open / ReadFrames (the way `demian annotate` does), resolves the
// embodiment preset by robot_type, and checks DescribeMotion over each whole episode:
//   * the gripper events are exactly the scripted ones, in order (none missing, none invented);
//   * every scripted direction word appears, in order, in a detected movement overlapping the
//     scripted phase in time (the measured state lags the command by a few frames);
//   * every detected direction word was commanded in a phase it overlaps (no invented motion).
// Also runs the reader's fixtures through the backend: the rebot arm (joints only) is described
// by joint names, never with Cartesian directions.

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "backend/kinematic.h"
#include "backend/reply.h"
#include "dataset/dataset.h"
#include "dataset/embodiment.h"
#include "testing/testing.h"

namespace demian::backend {
namespace {
namespace kinematic_sample_test {

using demian::testing::ReadFile;
using demian::testing::RunDemian;
using demian::testing::TempDir;

constexpr int64_t kLag = 8;  // frames the measured state may trail (or the smoothing lead) the command

struct ScriptPhase {
  std::string name;
  int64_t from = 0, to = 0;
  std::vector<std::string> motion;
  std::string gripper;  // "none" | "close" | "open"
};

struct ScriptEpisode {
  int64_t index = 0;
  std::string task;
  std::vector<ScriptPhase> phases;
};

std::vector<ScriptEpisode> ReadScript(const std::string& path) {
  std::vector<ScriptEpisode> out;
  std::istringstream lines(ReadFile(path));
  std::string line;
  while (std::getline(lines, line)) {
    if (line.empty()) continue;
    auto j = nlohmann::json::parse(line);
    ScriptEpisode ep;
    ep.index = j.at("episode_index").get<int64_t>();
    ep.task = j.at("task").get<std::string>();
    for (const auto& p : j.at("phases")) {
      ScriptPhase sp;
      sp.name = p.at("name").get<std::string>();
      sp.from = p.at("from").get<int64_t>();
      sp.to = p.at("to").get<int64_t>();
      sp.motion = p.at("motion").get<std::vector<std::string>>();
      sp.gripper = p.at("gripper").get<std::string>();
      ep.phases.push_back(sp);
    }
    out.push_back(ep);
  }
  return out;
}

bool Overlaps(int64_t a0, int64_t a1, int64_t b0, int64_t b1) { return a0 < b1 + kLag && b0 < a1 + kLag; }

std::string Show(const MotionSummary& m) {
  std::string s;
  for (const auto& p : m.phases) {
    s += "[" + std::to_string(p.from) + "," + std::to_string(p.to) + ") ";
    if (p.gripper_event != GripperEvent::kNone) {
      s += GripperEventName(p.gripper_event);
    } else {
      for (size_t i = 0; i < p.words.size(); ++i) s += (i ? "+" : "") + p.words[i];
    }
    s += "; ";
  }
  return s;
}

std::string Show(const ScriptEpisode& e) {
  std::string s;
  for (const auto& p : e.phases) {
    s += p.name + "[" + std::to_string(p.from) + "," + std::to_string(p.to) + ") ";
    for (size_t i = 0; i < p.motion.size(); ++i) s += (i ? "+" : "") + p.motion[i];
    if (p.gripper != "none") s += p.gripper;
    s += "; ";
  }
  return s;
}

class SampleGroundTruth : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("kinematic-sample");
    // Every atomic task of the sample suite once.
    root_ = demian::testing::SampleDataset({"--episodes", "7", "--size", "32x32"}, "sample", &err_);
    exit_code_ = root_.empty() ? 1 : 0;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    ASSERT_EQ(exit_code_, 0) << "demian sample failed: " << err_;
  }

  static TempDir* dir_;
  static std::string root_;
  static int exit_code_;
  static std::string err_;
};

TempDir* SampleGroundTruth::dir_ = nullptr;
std::string SampleGroundTruth::root_;
int SampleGroundTruth::exit_code_ = -1;
std::string SampleGroundTruth::err_;

struct Counts {
  int words = 0;
  int events = 0;
};

// Checks one episode's detected phases against its script; `all_words`: every scripted word
// must be found (else only the detected ones are checked for being commanded, in order).
void CheckEpisode(const ScriptEpisode& ep, const MotionSummary& m, bool all_words, Counts* counts) {
  const std::string context = "\n  script:   " + Show(ep) + "\n  detected: " + Show(m) + "\n  text: " + m.text;

  // Gripper events: exactly the script's, in order, each near its scripted phase.
  std::vector<std::pair<std::string, const ScriptPhase*>> want_events;
  for (const auto& p : ep.phases) {
    if (p.gripper != "none") want_events.push_back({p.gripper == "close" ? "closes" : "opens", &p});
  }
  std::vector<const MotionPhase*> got_events;
  for (const auto& p : m.phases) {
    if (p.gripper_event != GripperEvent::kNone) got_events.push_back(&p);
  }
  ASSERT_EQ(got_events.size(), want_events.size()) << context;
  for (size_t i = 0; i < got_events.size(); ++i) {
    EXPECT_EQ(GripperEventName(got_events[i]->gripper_event), want_events[i].first) << context;
    const ScriptPhase& sp = *want_events[i].second;
    EXPECT_TRUE(Overlaps(got_events[i]->from, got_events[i]->to, sp.from, sp.to))
        << "event at " << got_events[i]->from << " outside " << sp.name << context;
    ++counts->events;
  }

  if (all_words) {
    // Every scripted word, in order: matched to a detected movement at or after the previous
    // match that has the word and overlaps the scripted phase in time.
    size_t cursor = 0;
    for (const auto& sp : ep.phases) {
      for (const auto& w : sp.motion) {
        size_t found = m.phases.size();
        for (size_t k = cursor; k < m.phases.size(); ++k) {
          const auto& p = m.phases[k];
          if (std::find(p.words.begin(), p.words.end(), w) != p.words.end() && Overlaps(p.from, p.to, sp.from, sp.to)) {
            found = k;
            break;
          }
        }
        // One stroke may span several scripted phases that move the same way (approach then
        // descend are both "down"; x can keep increasing from the approach to a far cube through
        // the carry to a farther pad, with the lift in between): a movement already matched
        // that has the word and overlaps this phase counts.
        for (size_t k = cursor; found == m.phases.size() && k-- > 0;) {
          const auto& prev = m.phases[k];
          if (std::find(prev.words.begin(), prev.words.end(), w) != prev.words.end() &&
              Overlaps(prev.from, prev.to, sp.from, sp.to)) {
            found = k;
          }
        }
        EXPECT_LT(found, m.phases.size()) << "scripted '" << w << "' in " << sp.name << " not found in order" << context;
        if (found < m.phases.size()) cursor = found + 1;
        ++counts->words;
      }
    }
  }

  // No invented direction, and the detected ones in the script's order: each detected word was
  // commanded in a phase it overlaps, at or after the phase that explained the previous one.
  size_t script_cursor = 0;
  for (const auto& p : m.phases) {
    for (const auto& w : p.words) {
      size_t k = script_cursor;
      while (k < ep.phases.size() &&
             !(std::find(ep.phases[k].motion.begin(), ep.phases[k].motion.end(), w) != ep.phases[k].motion.end() &&
               Overlaps(p.from, p.to, ep.phases[k].from, ep.phases[k].to))) {
        ++k;
      }
      EXPECT_LT(k, ep.phases.size()) << "detected '" << w << "' at [" << p.from << "," << p.to
                                     << ") was not commanded there" << context;
      if (!all_words && k < ep.phases.size()) ++counts->words;
    }
    // The next movement may be explained by the same scripted phase (a diagonal split in two).
    for (size_t k = script_cursor; k < ep.phases.size(); ++k) {
      if (ep.phases[k].from <= p.from) script_cursor = k;
    }
  }
  EXPECT_LE(CountSentences(m.text), 2) << m.text;
}

// With the shipped preset as resolved for the sample (robot_type demian_sample_gripper): the
// gripper events are exact and nothing is invented; an axis moving less than motion_fraction of
// its range over the episode may go unnamed (the preset's relative threshold is meant for
// single-primitive segments, where it drops drift).
// One segment spanning episode `ep`, labelled with its task.
segment::Segment WholeEpisode(const dataset::Episode& ep, const std::string& id_prefix) {
  segment::Segment seg;
  seg.id = id_prefix + std::to_string(ep.index);
  seg.episode = ep.index;
  seg.to = ep.length;
  seg.task = ep.task;
  seg.label = ep.task;
  return seg;
}

TEST_F(SampleGroundTruth, ShippedPresetInventsNothing) {
  auto ds = dataset::Dataset::Open(root_);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  auto emb = dataset::ResolveEmbodiment((*ds)->info());
  ASSERT_TRUE(emb.ok()) << emb.status().ToString();
  ASSERT_TRUE(emb->eef_pos.has_value()) << "preset " << emb->name << " has no end-effector";
  std::vector<ScriptEpisode> script = ReadScript(root_ + "/meta/demian_script.jsonl");
  ASSERT_EQ(script.size(), (*ds)->episodes().size());
  Counts counts;
  for (const ScriptEpisode& ep : script) {
    SCOPED_TRACE("episode " + std::to_string(ep.index) + " '" + ep.task + "'");
    auto frames = (*ds)->ReadFrames(ep.index);
    ASSERT_TRUE(frames.ok()) << frames.status().ToString();
    auto m = DescribeMotion(*frames, 0, frames->frames, *emb, (*ds)->info().fps);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    ASSERT_TRUE(m->available);
    CheckEpisode(ep, *m, /*all_words=*/false, &counts);
  }
  EXPECT_GE(counts.words, 10);
  EXPECT_EQ(counts.events, 2 * static_cast<int>(script.size()));  // close + open in every task
}

// With the significance rule the script itself uses (an axis counts when it travels more than
// 2 cm; 1.5 cm here, as the measured state lags the command), every commanded direction and
// gripper event is found, in order, and nothing else.
TEST_F(SampleGroundTruth, EveryCommandedWordInOrder) {
  auto ds = dataset::Dataset::Open(root_);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  auto emb = dataset::ResolveEmbodiment((*ds)->info());
  ASSERT_TRUE(emb.ok()) << emb.status().ToString();
  emb->motion_fraction = 0;
  emb->min_displacement = 0.015;
  std::vector<ScriptEpisode> script = ReadScript(root_ + "/meta/demian_script.jsonl");
  ASSERT_EQ(script.size(), (*ds)->episodes().size());
  Counts counts;
  for (const ScriptEpisode& ep : script) {
    SCOPED_TRACE("episode " + std::to_string(ep.index) + " '" + ep.task + "'");
    auto frames = (*ds)->ReadFrames(ep.index);
    ASSERT_TRUE(frames.ok()) << frames.status().ToString();
    auto m = DescribeMotion(*frames, 0, frames->frames, *emb, (*ds)->info().fps);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    ASSERT_TRUE(m->available);
    CheckEpisode(ep, *m, /*all_words=*/true, &counts);
  }
  EXPECT_GE(counts.words, 10);
  EXPECT_EQ(counts.events, 2 * static_cast<int>(script.size()));  // close + open in every task
}

TEST_F(SampleGroundTruth, BackendAnswersEverySegmentOfTheSample) {
  auto ds = dataset::Dataset::Open(root_);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  auto emb = dataset::ResolveEmbodiment((*ds)->info());
  ASSERT_TRUE(emb.ok()) << emb.status().ToString();
  auto made = MakeKinematicBackend();
  ASSERT_TRUE(made.ok());
  for (const auto& ep : (*ds)->episodes()) {
    auto frames = (*ds)->ReadFrames(ep.index);
    ASSERT_TRUE(frames.ok()) << frames.status().ToString();
    auto meta = (*ds)->Metadata(ep.index);
    ASSERT_TRUE(meta.ok()) << meta.status().ToString();
    const segment::Segment seg = WholeEpisode(ep, "sample");
    AnnotationRequest req;
    req.segment = &seg;
    req.aspects = AllAspects();
    req.frames = &*frames;
    req.metadata = meta->has_value() ? &**meta : nullptr;
    req.embodiment = &*emb;
    AnnotationReply reply;
    (*made)->Submit(req, [&](AnnotationReply r) { reply = std::move(r); });
    for (const auto& aspect : AllAspects()) {
      const AspectResult& r = reply.results[aspect];
      if (aspect == "scene_composition" && !meta->has_value()) {
        EXPECT_EQ(r.status, AnnotationStatus::kUnavailable);
        continue;
      }
      EXPECT_EQ(r.status, AnnotationStatus::kOk) << aspect << ": " << r.error;
      EXPECT_LE(CountSentences(r.text), 2) << r.text;
      if (getenv("KINEMATIC_SHOW")) std::cerr << ep.index << " " << aspect << ": " << r.text << "\n";
    }
    // The pick task names the cube it manipulates when the metadata lists it.
    if (ep.task.find("cube") != std::string::npos && meta->has_value()) {
      EXPECT_NE(reply.results["physical_motion"].text.find("cube"), std::string::npos)
          << reply.results["physical_motion"].text;
    }
  }
}

// The scene caption carries what a VLM would see: a pick-and-place episode's caption names its
// cube's and its pad's colours (read from extras/episode_XXXXXX/ep_meta.json through
// Dataset::Metadata, as `demian annotate` does), with a place for each; the same metadata
// without the layout falls back to the names alone.
TEST_F(SampleGroundTruth, PickAndPlaceSceneNamesTheColours) {
  auto ds = dataset::Dataset::Open(root_);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  auto made = MakeKinematicBackend();
  ASSERT_TRUE(made.ok());
  int pick_episodes = 0;
  for (const auto& ep : (*ds)->episodes()) {
    // "pick up the red cube and place it on the green pad"
    const std::string prefix = "pick up the ";
    if (ep.task.rfind(prefix, 0) != 0) continue;
    const std::string cube = ep.task.substr(prefix.size(), ep.task.find(" cube") - prefix.size()) + " cube";
    const size_t on = ep.task.rfind("on the ") + 7;
    const std::string pad = ep.task.substr(on, ep.task.find(" pad", on) - on) + " pad";
    auto meta = (*ds)->Metadata(ep.index);
    ASSERT_TRUE(meta.ok() && meta->has_value()) << "episode " << ep.index;
    ASSERT_TRUE((*meta)->raw.contains("objects") && (*meta)->raw.contains("fixture_list"));
    const segment::Segment seg = WholeEpisode(ep, "scene");
    AnnotationRequest req;
    req.segment = &seg;
    req.aspects = {"scene_composition", "reasoning"};
    req.metadata = &**meta;
    AnnotationReply reply;
    (*made)->Submit(req, [&](AnnotationReply r) { reply = std::move(r); });
    const std::string& scene = reply.results["scene_composition"].text;
    SCOPED_TRACE("episode " + std::to_string(ep.index) + " '" + ep.task + "': " + scene);
    EXPECT_EQ(reply.results["scene_composition"].status, AnnotationStatus::kOk);
    EXPECT_TRUE(scene.find("a " + cube + " near the robot") != std::string::npos ||
                scene.find("a " + cube + " far from the robot") != std::string::npos);
    EXPECT_NE(scene.find(pad), std::string::npos);
    EXPECT_NE(scene.find(" on the left"), std::string::npos);   // the cubes' slots are at +y
    EXPECT_NE(scene.find(" on the right"), std::string::npos);  // the pads' at -y
    EXPECT_LE(CountSentences(scene), 2);
    // The reasoning caption calls the handled cube by its colour.
    EXPECT_NE(reply.results["reasoning"].text.find("the " + cube), std::string::npos) << reply.results["reasoning"].text;

    // Fallback: the same metadata without the layout says what it said before.
    dataset::EpisodeMeta names_only = **meta;
    names_only.raw.erase("objects");
    names_only.raw.erase("fixture_list");
    std::string fallback = DescribeScene(&names_only).value_or("");
    EXPECT_NE(fallback.find(" on it."), std::string::npos) << fallback;
    EXPECT_EQ(fallback.find("near the robot"), std::string::npos) << fallback;
    ++pick_episodes;
  }
  EXPECT_EQ(pick_episodes, 4);  // the sample suite's four pick-and-place tasks
}

TEST(KinematicFixtures, JointOnlyRebotArmUsesJointWords) {
  DEMIAN_FIXTURE_OR_SKIP(path, "lerobot/rebot_devarm_v30");
  auto ds = dataset::Dataset::Open(path);
  ASSERT_TRUE(ds.ok()) << ds.status().ToString();
  auto emb = dataset::ResolveEmbodiment((*ds)->info());
  ASSERT_TRUE(emb.ok()) << emb.status().ToString();
  ASSERT_FALSE(emb->eef_pos.has_value());
  ASSERT_FALSE(emb->joints.empty());
  const auto& ep = (*ds)->episodes().front();
  auto frames = (*ds)->ReadFrames(ep.index);
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();
  auto m = DescribeMotion(*frames, 0, frames->frames, *emb, (*ds)->info().fps);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  ASSERT_TRUE(m->available);
  EXPECT_EQ(m->source, MotionSource::kJoints);
  EXPECT_FALSE(m->phases.empty()) << m->text;
  for (const char* cartesian : {"forward", "backward", " up", " down"}) {
    EXPECT_EQ(m->text.find(cartesian), std::string::npos) << m->text;
  }
  // Every movement names a joint of the preset.
  for (const auto& p : m->phases) {
    for (const auto& w : p.words) {
      bool known = std::any_of(emb->joints.begin(), emb->joints.end(), [&](const dataset::JointSpec& j) {
        return w.find(j.positive_word) != std::string::npos || w.find(j.negative_word) != std::string::npos;
      });
      EXPECT_TRUE(known) << w;
    }
  }
  EXPECT_LE(CountSentences(m->text), 2) << m->text;
  std::cerr << "rebot: " << m->text << "\n";
}

}  // namespace kinematic_sample_test
}  // namespace
}  // namespace demian::backend
