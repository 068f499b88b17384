// corpus.h — the annotated episodes of one dataset, as the instruct module reads them.
//
// LoadCorpus joins a store's segments and annotations for one dataset (matched by the dataset's
// id()) into episodes with their segments in frame order and, per segment, one caption per
// aspect. When the store holds several annotations of a (segment, aspect) — other backends,
// models or prompt versions — an `ok` one wins, then the most recent (the export rule). Only
// `ok` annotations with non-empty text count as captions.
//
// InitialFrames picks the instructor's input for a segment: three RGB frames of the initial
// observation — frame `from` of the first three cameras when the dataset has at least three
// present cameras; otherwise the first three of ten uniformly sampled frames of the segment from
// the first present camera (`*note` says which, for the user).
//
// Ownership: results are owned values; each call opens the store read-only
// (store::Store::OpenReadOnly) and closes it before returning, so it works beside a reader.
// Thread-safety: functions; each opens what it reads.
#pragma once

#include <array>
#include <map>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "dataset/dataset.h"

namespace demian::instruct {

struct CorpusSegment {
  std::string segment_id;
  int64_t from = 0;
  int64_t to = 0;
  std::map<std::string, std::string> captions;  // aspect -> ok text
};

struct CorpusEpisode {
  int64_t episode = 0;
  std::string task;
  std::vector<CorpusSegment> segments;  // frame order
};

// Errors: NotFound (store), Corrupt (not a store); InvalidArgument when the store holds no
// segment of this dataset.
Result<std::vector<CorpusEpisode>> LoadCorpus(const std::string& store_path, const dataset::Dataset& ds);

// The dataset root recorded in the store when it holds exactly one dataset.
Result<std::string> StoreDatasetRoot(const std::string& store_path);

// width/height 0 = native size.
Result<std::vector<Image>> InitialFrames(const dataset::Dataset& ds, int64_t episode, int64_t from, int64_t to,
                                         int width, int height, std::string* note);

}  // namespace demian::instruct
