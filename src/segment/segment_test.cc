#include "segment/segment.h"

#include <gtest/gtest.h>

#include <map>
#include <set>

namespace demian::segment {
namespace {
namespace segment_test {

using dataset::Embodiment;
using dataset::Episode;
using dataset::FrameData;
using dataset::LabelSpan;

// A dataset held in memory: the test seam for the segmenter. State is one value per frame:
// the gripper's raw reading.
class FakeDataset : public dataset::Dataset {
 public:
  explicit FakeDataset(double fps = 10) {
    info_.fps = fps;
    info_.state_dim = 1;
  }

  void Add(int64_t index, std::string task, std::vector<double> gripper, std::vector<LabelSpan> labels = {}) {
    Episode ep;
    ep.index = index;
    ep.length = static_cast<int64_t>(gripper.size());
    ep.task = std::move(task);
    episodes_.push_back(ep);
    gripper_[index] = std::move(gripper);
    labels_[index] = std::move(labels);
  }

  const dataset::Info& info() const override { return info_; }
  const std::vector<Episode>& episodes() const override { return episodes_; }
  std::string id() const override { return "fake"; }
  Result<FrameData> ReadFrames(int64_t e) const override {
    auto it = gripper_.find(e);
    if (it == gripper_.end()) return Status::NotFound("fake: no episode " + std::to_string(e));
    FrameData f;
    f.frames = static_cast<int64_t>(it->second.size());
    f.state_dim = 1;
    f.state = it->second;
    for (int64_t i = 0; i < f.frames; ++i) f.timestamp.push_back(static_cast<double>(i) / info_.fps);
    return f;
  }
  Result<dataset::VideoSource> Video(int64_t, const std::string&) const override {
    return Status::NotFound("fake: no video");
  }
  Result<std::vector<LabelSpan>> Labels(int64_t e) const override { return labels_.at(e); }
  Result<std::optional<dataset::EpisodeMeta>> Metadata(int64_t) const override {
    return std::optional<dataset::EpisodeMeta>();
  }

 private:
  dataset::Info info_;
  std::vector<Episode> episodes_;
  std::map<int64_t, std::vector<double>> gripper_;
  std::map<int64_t, std::vector<LabelSpan>> labels_;
};

// Gripper trace built from runs of (value, frames).
std::vector<double> Trace(std::initializer_list<std::pair<double, int>> runs) {
  std::vector<double> v;
  for (auto [value, n] : runs) v.insert(v.end(), n, value);
  return v;
}

Embodiment GripperOnState0(double min_segment_seconds = 0.5) {
  Embodiment e;
  e.name = "test";
  dataset::GripperSpec g;
  g.index = 0;
  g.open_value = 1.0;
  g.closed_value = 0.0;
  e.gripper = g;
  e.min_segment_seconds = min_segment_seconds;
  return e;
}

void ExpectContiguous(const std::vector<Segment>& segs, int64_t length) {
  ASSERT_FALSE(segs.empty());
  EXPECT_EQ(segs.front().from, 0);
  EXPECT_EQ(segs.back().to, length);
  for (size_t i = 0; i + 1 < segs.size(); ++i) EXPECT_EQ(segs[i].to, segs[i + 1].from);
  for (const auto& s : segs) EXPECT_LT(s.from, s.to);
}

TEST(Segment, ParseStrategy) {
  EXPECT_EQ(*ParseStrategy("gripper"), Strategy::kGripper);
  EXPECT_EQ(*ParseStrategy("labels"), Strategy::kLabels);
  EXPECT_EQ(*ParseStrategy("episode"), Strategy::kEpisode);
  auto bad = ParseStrategy("phases");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_STREQ(StrategyName(Strategy::kLabels), "labels");
}

TEST(Segment, IdIsDeterministicAndDependsOnEveryPart) {
  std::string id = SegmentId("ds", 3, 10, 20);
  EXPECT_EQ(id.size(), 16u);
  EXPECT_EQ(id, SegmentId("ds", 3, 10, 20));
  std::set<std::string> ids = {id, SegmentId("ds2", 3, 10, 20), SegmentId("ds", 4, 10, 20),
                               SegmentId("ds", 3, 11, 20), SegmentId("ds", 3, 10, 21),
                               // the separator keeps "1|23" and "12|3" apart
                               SegmentId("ds", 1, 23, 30), SegmentId("ds", 12, 3, 30)};
  EXPECT_EQ(ids.size(), 7u);
}

TEST(Segment, EpisodeStrategyIsOneSegmentPerEpisode) {
  FakeDataset ds;
  ds.Add(0, "pick the cube", Trace({{1, 30}}));
  ds.Add(5, "", Trace({{1, 12}}));
  auto segs = SegmentDataset(ds, Strategy::kEpisode, Embodiment{});
  ASSERT_TRUE(segs.ok()) << segs.status().ToString();
  ASSERT_EQ(segs->size(), 2u);
  EXPECT_EQ((*segs)[0].label, "pick the cube");
  EXPECT_EQ((*segs)[0].to, 30);
  EXPECT_EQ((*segs)[1].episode, 5);
  EXPECT_EQ((*segs)[1].label, "episode 5");
  EXPECT_EQ((*segs)[1].id, SegmentId("fake", 5, 0, 12));
  EXPECT_EQ((*segs)[1].strategy, Strategy::kEpisode);
}

TEST(Segment, DoubleGraspBecomesTwoClipsCutBetweenReleaseAndNextGrasp) {
  FakeDataset ds;
  // open 20, closed 30 (grasp at 20), open 20 (release at 50), closed 30 (grasp at 70),
  // open 20 (release at 100).
  ds.Add(0, "open both doors", Trace({{1, 20}, {0, 30}, {1, 20}, {0, 30}, {1, 20}}));
  auto segs = SegmentEpisode(ds, ds.episodes()[0], Strategy::kGripper, GripperOnState0());
  ASSERT_TRUE(segs.ok()) << segs.status().ToString();
  ASSERT_EQ(segs->size(), 2u);
  ExpectContiguous(*segs, 120);
  EXPECT_EQ((*segs)[0].to, 60);  // midway between release (50) and the next grasp (70)
  EXPECT_EQ((*segs)[0].label, "open both doors (part 1 of 2)");
  EXPECT_EQ((*segs)[1].label, "open both doors (part 2 of 2)");
  EXPECT_EQ((*segs)[0].prev_label, "");
  EXPECT_EQ((*segs)[0].next_label, (*segs)[1].label);
  EXPECT_EQ((*segs)[1].prev_label, (*segs)[0].label);
  EXPECT_EQ((*segs)[1].next_label, "");
  EXPECT_EQ((*segs)[0].primitive_index, 0);
  EXPECT_EQ((*segs)[1].primitive_index, 1);
  EXPECT_EQ((*segs)[1].primitive_count, 2);
  EXPECT_EQ((*segs)[0].task, "open both doors");
  EXPECT_EQ((*segs)[1].id, SegmentId("fake", 0, 60, 120));
}

TEST(Segment, NoiseBetweenThresholdsDoesNotSplit) {
  FakeDataset ds;
  // One grasp; while closed the reading flickers up to 0.6 (below open_above 0.65) and while
  // open down to 0.4 (above close_below 0.35): hysteresis keeps the state.
  std::vector<double> g = Trace({{0.9, 20}});
  for (int i = 0; i < 40; ++i) g.push_back(i % 2 ? 0.1 : 0.6);
  for (int i = 0; i < 40; ++i) g.push_back(i % 2 ? 0.95 : 0.4);
  for (int i = 0; i < 40; ++i) g.push_back(i % 2 ? 0.1 : 0.6);
  for (int i = 0; i < 20; ++i) g.push_back(0.9);
  ds.Add(0, "wipe", g);
  auto segs = SegmentEpisode(ds, ds.episodes()[0], Strategy::kGripper, GripperOnState0());
  ASSERT_TRUE(segs.ok());
  // Two real grasps (frames 20-60 and 100-140), no more despite 160 flickering frames.
  ASSERT_EQ(segs->size(), 2u);
  ExpectContiguous(*segs, 160);
  EXPECT_EQ((*segs)[0].to, 81);  // release at 61, next grasp at 101
}

TEST(Segment, ShortClipsMergeIntoANeighbour) {
  FakeDataset ds(10);
  // Two grasps only 0.4 s apart: the first clip would be [0, 12) = 1.2 s, the second a
  // little longer; with min_segment_seconds 2 they must merge into one.
  ds.Add(0, "stack", Trace({{1, 5}, {0, 5}, {1, 4}, {0, 5}, {1, 5}}));
  auto segs = SegmentEpisode(ds, ds.episodes()[0], Strategy::kGripper, GripperOnState0(2.0));
  ASSERT_TRUE(segs.ok());
  ASSERT_EQ(segs->size(), 1u);
  EXPECT_EQ((*segs)[0].label, "stack");
  EXPECT_EQ((*segs)[0].to, 24);

  // Three grasps where the middle clip is short: it joins its shorter neighbour and the other
  // clip stays. Clips: [0,27) [27,33) [33,80) before merging with min 1.0 s = 10 frames.
  FakeDataset ds3(10);
  ds3.Add(0, "sort", Trace({{1, 20}, {0, 5}, {1, 4}, {0, 3}, {1, 2}, {0, 30}, {1, 16}}));
  segs = SegmentEpisode(ds3, ds3.episodes()[0], Strategy::kGripper, GripperOnState0(1.0));
  ASSERT_TRUE(segs.ok());
  ASSERT_EQ(segs->size(), 2u);
  ExpectContiguous(*segs, 80);
  for (const auto& s : *segs) EXPECT_GE(s.to - s.from, 10);
  EXPECT_EQ((*segs)[0].to, 33);
  EXPECT_EQ((*segs)[1].label, "sort (part 2 of 2)");
}

TEST(Segment, WithoutGripperOrGraspTheEpisodeIsOneSegment) {
  FakeDataset ds;
  ds.Add(0, "push the button", Trace({{1, 50}}));            // never closes
  ds.Add(1, "carry", Trace({{0, 10}, {1, 10}, {0.5, 10}}));  // starts closed, opens, no grasp
  ds.Add(2, "hold", Trace({{1, 10}, {0, 40}}));              // grasps, never releases
  auto segs = SegmentDataset(ds, Strategy::kGripper, GripperOnState0());
  ASSERT_TRUE(segs.ok());
  ASSERT_EQ(segs->size(), 3u);
  for (const auto& s : *segs) {
    EXPECT_EQ(s.from, 0);
    EXPECT_EQ(s.primitive_count, 1);
    EXPECT_EQ(s.label, s.task);
  }
  // No gripper in the embodiment, or an index the data does not have.
  segs = SegmentDataset(ds, Strategy::kGripper, Embodiment{});
  ASSERT_TRUE(segs.ok());
  EXPECT_EQ(segs->size(), 3u);
  Embodiment wrong = GripperOnState0();
  wrong.gripper->index = 4;
  segs = SegmentDataset(ds, Strategy::kGripper, wrong);
  ASSERT_TRUE(segs.ok());
  EXPECT_EQ(segs->size(), 3u);
}

TEST(Segment, GraspWithoutReleaseEndsTheLastClipAtTheEpisodeEnd) {
  FakeDataset ds;
  ds.Add(0, "put away", Trace({{1, 10}, {0, 20}, {1, 20}, {0, 30}}));
  auto segs = SegmentEpisode(ds, ds.episodes()[0], Strategy::kGripper, GripperOnState0());
  ASSERT_TRUE(segs.ok());
  ASSERT_EQ(segs->size(), 2u);
  EXPECT_EQ((*segs)[0].to, 40);
  EXPECT_EQ((*segs)[1].to, 80);
}

TEST(Segment, LabelsBecomeContiguousSpans) {
  FakeDataset ds;
  ds.Add(0, "make coffee", Trace({{1, 100}}),
         {{60, 90, "press the button"}, {10, 40, "pick the mug"}, {40, 60, "place the mug"}});
  ds.Add(1, "idle", Trace({{1, 20}}));  // no labels: whole episode, task label
  auto segs = SegmentDataset(ds, Strategy::kLabels, Embodiment{});
  ASSERT_TRUE(segs.ok());
  ASSERT_EQ(segs->size(), 4u);
  std::vector<Segment> ep0(segs->begin(), segs->begin() + 3);
  ExpectContiguous(ep0, 100);
  EXPECT_EQ(ep0[0].label, "pick the mug");
  EXPECT_EQ(ep0[0].to, 40);
  EXPECT_EQ(ep0[1].label, "place the mug");
  EXPECT_EQ(ep0[2].label, "press the button");
  EXPECT_EQ(ep0[2].prev_label, "place the mug");
  EXPECT_EQ(ep0[1].next_label, "press the button");
  EXPECT_EQ(ep0[2].primitive_count, 3);
  EXPECT_EQ((*segs)[3].label, "idle");
  EXPECT_EQ((*segs)[3].strategy, Strategy::kLabels);
}

TEST(Segment, LabelsOutsideTheEpisodeAreClippedOrDropped) {
  FakeDataset ds;
  ds.Add(0, "t", Trace({{1, 50}}), {{-5, 20, "a"}, {20, 20, "empty"}, {45, 80, "b"}, {90, 99, "beyond"}});
  auto segs = SegmentEpisode(ds, ds.episodes()[0], Strategy::kLabels, Embodiment{});
  ASSERT_TRUE(segs.ok());
  ASSERT_EQ(segs->size(), 2u);
  ExpectContiguous(*segs, 50);
  EXPECT_EQ((*segs)[0].label, "a");
  EXPECT_EQ((*segs)[1].from, 45);
}

TEST(Segment, ReadErrorsPropagate) {
  FakeDataset ds;
  ds.Add(0, "t", Trace({{1, 10}}));
  Episode ghost;
  ghost.index = 9;
  ghost.length = 10;
  auto segs = SegmentEpisode(ds, ghost, Strategy::kGripper, GripperOnState0());
  ASSERT_FALSE(segs.ok());
  EXPECT_EQ(segs.status().code(), StatusCode::kNotFound);
}

}  // namespace segment_test
}  // namespace
}  // namespace demian::segment
