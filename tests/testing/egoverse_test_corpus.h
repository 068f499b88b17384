// egoverse_test_corpus.h — test-only: the two EgoVerse episodes the dataset and CLI tests share.
//
// World frame: gravity-aligned, +z up (as Aria MPS writes it). The wearer stands at the origin
// looking along world +x with the head at 1.6 m: the camera's +z (forward) is world +x, its +x
// (right) world -y, its +y (down) world -z, i.e. quaternion (w, x, y, z) = (0.5, -0.5, 0.5, -0.5).
//
// Episode A "2026-03-15-14-22-10-000000.zarr": 150 frames at 30 fps (arrays padded to 200),
//   right hand: frames 0-49 reaches forward 0.3 -> 0.6 m (world +x), 50-99 lifts 1.0 -> 1.3 m,
//   100-149 comes back to x 0.3; left hand still at (0.3, 0.2, 0.9), frames 10-14 carry the 1e9
//   "not tracked" sentinel. Spans (end inclusive): "reach for the towel" 0-59, "lift the towel"
//   60-99, "bring the towel back" 100-149.
// Episode B "2026-03-15-14-25-00-000000.zarr": 100 frames (no padding), left hand lifts 0.9 ->
//   1.2 m over frames 20-79, right hand never tracked (every row the sentinel); one span "raise
//   the cup" 0-99.
// Ownership: the specs are values; WriteCorpus writes both episodes under `root` and keeps
// nothing. Thread-safety: free functions; concurrent WriteCorpus calls need distinct roots.
#pragma once

#include <string>

#include "testing/egoverse_test_writer.h"

namespace demian::dataset::egoverse_fixture {

inline double Ease(int64_t i, int64_t i0, int64_t i1, double a, double b) {
  if (i <= i0) return a;
  if (i >= i1) return b;
  double t = static_cast<double>(i - i0) / static_cast<double>(i1 - i0);
  t = t * t * (3 - 2 * t);
  return a + (b - a) * t;
}

inline Pose HeadPose() { return {0.0, 0.0, 1.6, 0.5, -0.5, 0.5, -0.5}; }
inline Pose HandAt(double x, double y, double z) { return {x, y, z, 1.0, 0.0, 0.0, 0.0}; }
inline Pose Sentinel() { return {kSentinel, kSentinel, kSentinel, kSentinel, kSentinel, kSentinel, kSentinel}; }

inline const char* kEpisodeA = "2026-03-15-14-22-10-000000.zarr";
inline const char* kEpisodeB = "2026-03-15-14-25-00-000000.zarr";

inline EpisodeSpec EpisodeA() {
  EpisodeSpec s;
  s.name = kEpisodeA;
  s.frames = 150;
  s.task_name = "fold_clothes";
  s.task_description = "fold the towel on the table";
  for (int64_t i = 0; i < s.frames; ++i) {
    double x = i < 100 ? Ease(i, 0, 49, 0.3, 0.6) : Ease(i, 100, 149, 0.6, 0.3);
    double z = Ease(i, 50, 99, 1.0, 1.3);
    s.right.push_back(HandAt(x, -0.2, z));
    s.left.push_back(i >= 10 && i < 15 ? Sentinel() : HandAt(0.3, 0.2, 0.9));
    s.head.push_back(HeadPose());
  }
  s.annotations = {Span("reach for the towel", 0, 59), Span("lift the towel", 60, 99), Span("bring the towel back", 100, 149)};
  return s;
}

inline EpisodeSpec EpisodeB() {
  EpisodeSpec s;
  s.name = kEpisodeB;
  s.frames = 100;
  s.task_name = "pick_place";
  s.task_description = "raise the cup";
  for (int64_t i = 0; i < s.frames; ++i) {
    s.left.push_back(HandAt(0.35, 0.15, Ease(i, 20, 79, 0.9, 1.2)));
    s.right.push_back(Sentinel());
    s.head.push_back(HeadPose());
  }
  s.annotations = {Span("raise the cup", 0, 99)};
  return s;
}

inline void WriteCorpus(const std::string& root) {
  WriteEpisode(root, EpisodeA());
  WriteEpisode(root, EpisodeB());
}

}  // namespace demian::dataset::egoverse_fixture
