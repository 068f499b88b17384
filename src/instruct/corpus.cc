#include "instruct/corpus.h"

#include <algorithm>
#include <filesystem>

#include "sql/duck.h"
#include "store/store.h"
#include "video/frames.h"

namespace demian::instruct {

Result<std::string> StoreDatasetRoot(const std::string& store_path) {
  DEMIAN_ASSIGN_OR_RETURN(auto st, store::Store::OpenReadOnly(store_path));
  DEMIAN_ASSIGN_OR_RETURN(auto roots, st.connection().Query("SELECT DISTINCT dataset_root FROM st.segments"));
  if (roots.rows() != 1)
    return Status::InvalidArgument(store_path + " holds " + std::to_string(roots.rows()) +
                                   " datasets; pass --dataset to choose one");
  return roots.String(0, 0);
}

Result<std::vector<CorpusEpisode>> LoadCorpus(const std::string& store_path, const dataset::Dataset& ds) {
  DEMIAN_ASSIGN_OR_RETURN(auto st, store::Store::OpenReadOnly(store_path));
  DEMIAN_ASSIGN_OR_RETURN(
      auto t, st.connection().Query(
                  "SELECT s.segment_id, s.episode_index, s.from_frame, s.to_frame, s.task, c.aspect, c.text "
                  "FROM st.segments s LEFT JOIN (SELECT segment_id, aspect, text FROM (" +
                  store::LatestAnnotationsSql({}, "st.annotations") +
                  ") WHERE status = 'ok' AND text IS NOT NULL AND length(trim(text)) > 0) c ON c.segment_id = s.segment_id "
                        "WHERE s.dataset_id = " + sql::Quote(ds.id()) +
                        " ORDER BY s.episode_index, s.from_frame, c.aspect"));
  if (t.rows() == 0)
    return Status::InvalidArgument(store_path + " holds no segment of dataset " + ds.info().root +
                                   " (id " + ds.id() + "); annotate it first");
  std::vector<CorpusEpisode> out;
  for (size_t r = 0; r < t.rows(); ++r) {
    int64_t ep = t.Int(1, r);
    if (out.empty() || out.back().episode != ep) out.push_back({ep, t.String(4, r), {}});
    auto& segs = out.back().segments;
    const std::string& id = t.String(0, r);
    if (segs.empty() || segs.back().segment_id != id) segs.push_back({id, t.Int(2, r), t.Int(3, r), {}});
    if (!t.IsNull(5, r)) segs.back().captions[t.String(5, r)] = t.String(6, r);
  }
  return out;
}

Result<std::vector<Image>> InitialFrames(const dataset::Dataset& ds, int64_t episode, int64_t from, int64_t to,
                                         int width, int height, std::string* note) {
  std::vector<std::string> cams;
  for (const auto& c : ds.info().cameras)
    if (c.present) cams.push_back(c.key);
  if (cams.empty()) return Status::InvalidArgument(ds.info().root + ": dataset has no camera with frames");
  video::SampleOptions so;
  so.width = width;
  so.height = height;
  std::vector<Image> frames;
  if (cams.size() >= 3) {
    if (note) *note = "frame " + std::to_string(from) + " of cameras " + cams[0] + ", " + cams[1] + ", " + cams[2];
    for (int k = 0; k < 3; ++k) {
      DEMIAN_ASSIGN_OR_RETURN(auto src, ds.Video(episode, cams[k]));
      DEMIAN_ASSIGN_OR_RETURN(auto one, video::SampleFrames(src, {from}, so));
      frames.push_back(std::move(one.at(0)));
    }
    return frames;
  }
  auto idx = video::UniformIndices(from, to, 10);
  if (idx.size() > 3) idx.resize(3);
  if (idx.empty()) return Status::InvalidArgument("episode " + std::to_string(episode) + ": empty segment");
  if (note)
    *note = "only " + std::to_string(cams.size()) + " camera(s): the first three of ten uniformly sampled frames of " +
            cams[0];
  DEMIAN_ASSIGN_OR_RETURN(auto src, ds.Video(episode, cams[0]));
  return video::SampleFrames(src, idx, so);
}

}  // namespace demian::instruct
