#include "instruct/instructor.h"

#include <algorithm>
#include <chrono>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <set>

#include "common/hash.h"
#include "dataset/dataset.h"
#include "instruct/corpus.h"
#include "instruct/embedding_cache.h"
#include "common/log.h"

namespace demian::instruct {

namespace {

std::vector<std::string> Words(const std::string& text) {
  std::vector<std::string> words;
  std::string cur;
  for (unsigned char c : text) {
    if (std::isalnum(c)) {
      cur.push_back(static_cast<char>(std::tolower(c)));
    } else if (!cur.empty()) {
      words.push_back(std::move(cur));
      cur.clear();
    }
  }
  if (!cur.empty()) words.push_back(std::move(cur));
  return words;
}

// Term counts: unigrams and bigrams ("a b").
std::map<std::string, double> Terms(const std::string& text) {
  auto w = Words(text);
  std::map<std::string, double> tf;
  for (size_t i = 0; i < w.size(); ++i) {
    tf[w[i]] += 1;
    if (i + 1 < w.size()) tf[w[i] + " " + w[i + 1]] += 1;
  }
  return tf;
}

bool ValidImage(const Image& im) {
  return im.width > 0 && im.height > 0 && im.rgb.size() == static_cast<size_t>(im.width) * im.height * 3;
}

}  // namespace

std::vector<float> EmbedFrames(const std::vector<Image>& frames) {
  std::vector<float> v;
  if (frames.empty()) return v;
  v.reserve(kEmbeddingDim);
  for (int f = 0; f < 3; ++f) {
    const Image& im = frames[std::min<size_t>(f, frames.size() - 1)];
    if (!ValidImage(im)) {  // a malformed frame contributes nothing rather than reading past its bytes
      v.insert(v.end(), kThumbSide * kThumbSide * 3, 0.f);
      continue;
    }
    for (int cy = 0; cy < kThumbSide; ++cy) {
      int y0 = cy * im.height / kThumbSide, y1 = std::max(y0 + 1, (cy + 1) * im.height / kThumbSide);
      for (int cx = 0; cx < kThumbSide; ++cx) {
        int x0 = cx * im.width / kThumbSide, x1 = std::max(x0 + 1, (cx + 1) * im.width / kThumbSide);
        double sum[3] = {0, 0, 0};
        for (int y = y0; y < std::min(y1, im.height); ++y) {
          const uint8_t* p = im.pixel(x0, y);
          for (int x = x0; x < std::min(x1, im.width); ++x, p += 3) {
            sum[0] += p[0];
            sum[1] += p[1];
            sum[2] += p[2];
          }
        }
        double n = static_cast<double>(std::min(y1, im.height) - y0) * (std::min(x1, im.width) - x0);
        for (double s : sum) v.push_back(static_cast<float>(s / (255.0 * std::max(1.0, n))));
      }
    }
  }
  // Mean removal makes the cosine compare layout and colour contrast, not overall brightness.
  double mean = 0;
  for (float x : v) mean += x;
  mean /= v.size();
  double norm = 0;
  for (float& x : v) {
    x = static_cast<float>(x - mean);
    norm += static_cast<double>(x) * x;
  }
  if (norm > 0) {
    float inv = static_cast<float>(1.0 / std::sqrt(norm));
    for (float& x : v) x *= inv;
  }
  return v;
}

// Tf-idf over a few task descriptions, for "the nearest known task by text". Each document has
// a key (what a match returns) and a text.
class TextIndex {
 public:
  void Build(const std::vector<std::pair<std::string, std::string>>& docs) {
    std::vector<std::pair<std::string, std::map<std::string, double>>> tfs;
    std::map<std::string, int> df;
    for (const auto& [key, text] : docs) {
      auto tf = Terms(text);
      for (const auto& [term, n] : tf) df[term]++;
      tfs.emplace_back(key, std::move(tf));
    }
    const double n_docs = static_cast<double>(tfs.size());
    for (const auto& [term, n] : df) idf_[term] = std::log(1.0 + n_docs / n);
    for (auto& [key, tf] : tfs) docs_.push_back({key, Normalised(tf)});
  }

  // The key of the most similar document (cosine of tf-idf), skipping `hidden`; nullptr when no
  // document shares a term with `text`.
  const std::string* Nearest(const std::string& text, const std::string& hidden, double* sim) const {
    auto q = Normalised(Terms(text));
    const Doc* best = nullptr;
    double best_sim = 0;
    for (const auto& d : docs_) {
      if (d.key == hidden) continue;
      double s = 0;
      for (const auto& [t, w] : q)
        if (auto it = d.vec.find(t); it != d.vec.end()) s += w * it->second;
      if (s > best_sim) {
        best_sim = s;
        best = &d;
      }
    }
    *sim = best_sim;
    return best ? &best->key : nullptr;
  }

 private:
  struct Doc {
    std::string key;
    std::map<std::string, double> vec;  // L2-normalised tf-idf
  };
  std::map<std::string, double> Normalised(const std::map<std::string, double>& tf) const {
    std::map<std::string, double> v;
    double norm = 0;
    for (const auto& [t, n] : tf) {
      auto it = idf_.find(t);
      if (it == idf_.end()) continue;
      double w = n * it->second;
      v[t] = w;
      norm += w * w;
    }
    if (norm > 0)
      for (auto& [t, w] : v) w /= std::sqrt(norm);
    return v;
  }
  std::vector<Doc> docs_;
  std::map<std::string, double> idf_;
};

struct EmbeddedInstructor::Impl {
  results::RewardTable table;
  TaskMatcher matcher;  // points at `table`; Impl never moves
  InstructorOptions options;
  std::vector<IndexEntry> entries;
  std::map<std::string, std::vector<size_t>> by_text;    // folded dataset task -> entries
  std::map<std::string, std::vector<size_t>> by_reward;  // reward task key -> entries
  TextIndex reward_docs;  // key: results task; text: the dataset texts that map to it
  TextIndex store_docs;   // key: folded dataset task; for tasks no reward row covers

  // Nearest known task by text, skipping `hidden`; nullptr when nothing shares a term.
  const results::TaskRewards* NearestTask(const std::string& task, const std::string& hidden, double* sim) const {
    const std::string* key = reward_docs.Nearest(task, hidden, sim);
    return key ? table.Find(*key) : nullptr;
  }

  // Per (task, aspect) lists of the entries that have that caption, so no per-entry map lookup
  // happens while scanning.
  std::vector<std::string> folded;  // FoldTask(entries[i].task)
  std::map<std::string, std::vector<uint32_t>> text_aspect;    // folded text + '\x1f' + aspect
  std::map<std::string, std::vector<uint32_t>> reward_aspect;  // reward task + '\x1f' + aspect

  static float Dot(const float* a, const float* b) {
    // Eight partial sums: independent chains the compiler can pipeline (no -ffast-math needed).
    float s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    for (int k = 0; k < kEmbeddingDim; k += 8)
      for (int j = 0; j < 8; ++j) s[j] += a[k + j] * b[k + j];
    return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
  }

  // The entries' embeddings for the scan: each row quantised to int8 with its own scale (a quarter of
  // the bytes, so a scan of a large pool is not bound by memory bandwidth), with what bounds the
  // quantisation error of a dot product with it: the norms of the row's residual and of its
  // quantised value. Nearest screens every row with it and computes the exact float dot product
  // only for rows whose upper bound reaches the best lower bound, so it returns exactly what a
  // full float scan returns.
  std::vector<int8_t> qmatrix;
  std::vector<float> qscale;     // row ~= qmatrix row * qscale
  std::vector<float> qres_norm;  // || row - qmatrix row * qscale ||
  std::vector<float> qhat_norm;  // || qmatrix row * qscale ||
  std::vector<int64_t> episode_of;  // entries[i].episode, contiguous for the scan

  void Quantise() {
    const size_t n = entries.size();
    qmatrix.assign(n * kEmbeddingDim, 0);
    qscale.assign(n, 0.f);
    qres_norm.assign(n, 0.f);
    qhat_norm.assign(n, 0.f);
    episode_of.resize(n);
    for (size_t i = 0; i < n; ++i) {
      episode_of[i] = entries[i].episode;
      if (entries[i].embedding.size() != static_cast<size_t>(kEmbeddingDim)) continue;  // scores 0
      const float* x = entries[i].embedding.data();
      float mx = 0;
      for (int k = 0; k < kEmbeddingDim; ++k) mx = std::max(mx, std::fabs(x[k]));
      if (mx == 0) continue;
      const float scale = mx / 127.f;
      double res = 0, hat = 0;
      for (int k = 0; k < kEmbeddingDim; ++k) {
        float v = std::nearbyint(x[k] / scale);
        v = std::clamp(v, -127.f, 127.f);
        qmatrix[i * kEmbeddingDim + k] = static_cast<int8_t>(v);
        const double back = static_cast<double>(v) * scale;
        res += (x[k] - back) * (x[k] - back);
        hat += back * back;
      }
      qscale[i] = scale;
      qres_norm[i] = static_cast<float>(std::sqrt(res));
      qhat_norm[i] = static_cast<float>(std::sqrt(hat));
    }
  }

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
  __attribute__((target_clones("avx2", "default")))
#endif
  static int32_t DotQ(const int16_t* a, const int8_t* b) {
    int32_t s = 0;
    for (int k = 0; k < kEmbeddingDim; ++k) s += static_cast<int32_t>(a[k]) * static_cast<int32_t>(b[k]);
    return s;
  }

  // Nearest entry of `pool` (entries having the aspect) by frames, skipping `skip_episode` and,
  // when `skip_text` is non-empty, entries of that folded task text; -1 if none. Ties: the first
  // in pool order.
  long Nearest(const std::vector<uint32_t>* pool, const std::vector<float>& q, int64_t skip_episode,
               const std::string& skip_text, double* sim) const {
    *sim = 0;
    if (!pool) return -1;
    auto skipped = [&](uint32_t i) {
      return episode_of[i] == skip_episode || (!skip_text.empty() && folded[i] == skip_text);
    };
    const bool embed = q.size() == static_cast<size_t>(kEmbeddingDim);
    if (!embed) {  // no query frames: the first entry
      for (uint32_t i : *pool)
        if (!skipped(i)) return static_cast<long>(i);
      return -1;
    }
    // The query quantised to int16 (|values| <= 16383, so 576 products of int16 x int8 fit int32).
    float qmax = 0;
    double qnorm2 = 0;
    for (float v : q) {
      qmax = std::max(qmax, std::fabs(v));
      qnorm2 += static_cast<double>(v) * v;
    }
    int16_t qq[kEmbeddingDim];
    const float qstep = qmax > 0 ? qmax / 16383.f : 1.f;
    double qres2 = 0;
    for (int k = 0; k < kEmbeddingDim; ++k) {
      const float v = std::clamp(std::nearbyint(q[k] / qstep), -16383.f, 16383.f);
      qq[k] = static_cast<int16_t>(v);
      const double r = q[k] - static_cast<double>(v) * qstep;
      qres2 += r * r;
    }
    const float qnorm = static_cast<float>(std::sqrt(qnorm2)), qres = static_cast<float>(std::sqrt(qres2));
    // |q.x - qq.xq * qstep * scale| <= |q| |x - xq scale| + |q - qq qstep| |xq scale|; the slack
    // covers float rounding of the exact dot product and of the bound itself.
    constexpr float kSlack = 1e-4f;
    std::vector<float> approx(pool->size()), err(pool->size());
    float best_lower = -3;
    for (size_t j = 0; j < pool->size(); ++j) {
      const uint32_t i = (*pool)[j];
      if (skipped(i)) {
        err[j] = -1;  // marks a skipped row
        continue;
      }
      approx[j] = static_cast<float>(DotQ(qq, qmatrix.data() + static_cast<size_t>(i) * kEmbeddingDim)) * qstep *
                  qscale[i];
      err[j] = qnorm * qres_norm[i] + qres * qhat_norm[i] + kSlack;
      best_lower = std::max(best_lower, approx[j] - err[j]);
    }
    long best = -1;
    float best_sim = -2;
    for (size_t j = 0; j < pool->size(); ++j) {
      if (err[j] < 0 || approx[j] + err[j] < best_lower) continue;
      const uint32_t i = (*pool)[j];
      const auto& e = entries[i].embedding;
      const float s = e.size() == static_cast<size_t>(kEmbeddingDim) ? Dot(q.data(), e.data()) : 0.f;
      if (s > best_sim) {
        best_sim = s;
        best = static_cast<long>(i);
      }
    }
    if (best >= 0) *sim = best_sim;
    return best;
  }

  const std::vector<uint32_t>* Pool(const std::map<std::string, std::vector<uint32_t>>& m, const std::string& key,
                                    const std::string& aspect) const {
    auto it = m.find(key + '\x1f' + aspect);
    return it == m.end() ? nullptr : &it->second;
  }
};

EmbeddedInstructor::EmbeddedInstructor(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
EmbeddedInstructor::EmbeddedInstructor(EmbeddedInstructor&&) noexcept = default;
EmbeddedInstructor& EmbeddedInstructor::operator=(EmbeddedInstructor&&) noexcept = default;
EmbeddedInstructor::~EmbeddedInstructor() = default;

const std::vector<IndexEntry>& EmbeddedInstructor::entries() const { return impl_->entries; }

std::optional<std::string> EmbeddedInstructor::PhaseTask(const std::string& composite, int phase,
                                                         int phase_count) const {
  if (phase < 0 || phase >= phase_count) return std::nullopt;
  const auto word = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) != 0; };
  const std::string text = FoldTask(composite);
  struct Match {
    size_t begin, end;
    const std::string* task;  // the first indexed entry's spelling
  };
  std::vector<Match> found;
  for (const auto& [needle, at_entries] : impl_->by_text) {  // folded, each task once
    if (needle.empty()) continue;
    for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) {
      const size_t end = at + needle.size();
      if ((at > 0 && word(text[at - 1])) || (end < text.size() && word(text[end]))) continue;
      found.push_back({at, end, &impl_->entries[at_entries.front()].task});
    }
  }
  // Longest first; a match overlapping one already taken is dropped.
  std::stable_sort(found.begin(), found.end(),
                   [](const Match& a, const Match& b) { return a.end - a.begin > b.end - b.begin; });
  std::vector<Match> taken;
  for (const Match& m : found) {
    bool overlaps = false;
    for (const Match& t : taken) overlaps |= m.begin < t.end && t.begin < m.end;
    if (!overlaps) taken.push_back(m);
  }
  if (static_cast<int>(taken.size()) != phase_count) return std::nullopt;
  std::sort(taken.begin(), taken.end(), [](const Match& a, const Match& b) { return a.begin < b.begin; });
  return *taken[static_cast<size_t>(phase)].task;
}
const results::RewardTable& EmbeddedInstructor::rewards() const { return impl_->table; }
const results::TaskRewards* EmbeddedInstructor::MatchedRewards(const std::string& task) const {
  return impl_->matcher.Match(task);
}

Result<EmbeddedInstructor> EmbeddedInstructor::FromEntries(std::vector<IndexEntry> entries, results::RewardTable rewards,
                                                           const InstructorOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->table = std::move(rewards);
  impl->options = options;
  DEMIAN_ASSIGN_OR_RETURN(impl->matcher, TaskMatcher::Make(impl->table, options.task_map));
  impl->entries = std::move(entries);
  // Each known task's description: the dataset texts that map to it, else its results key.
  std::map<std::string, std::string> description;
  if (impl->entries.size() > (1u << 31)) return Status::InvalidArgument("index larger than 2^31 segments");
  for (size_t i = 0; i < impl->entries.size(); ++i) {
    const auto& e = impl->entries[i];
    impl->folded.push_back(FoldTask(e.task));
    impl->by_text[impl->folded.back()].push_back(i);
    for (const auto& [aspect, text] : e.captions)
      impl->text_aspect[impl->folded.back() + '\x1f' + aspect].push_back(static_cast<uint32_t>(i));
    if (const auto* tr = impl->matcher.Match(e.task)) {
      impl->by_reward[tr->task].push_back(i);
      for (const auto& [aspect, text] : e.captions)
        impl->reward_aspect[tr->task + '\x1f' + aspect].push_back(static_cast<uint32_t>(i));
      auto& d = description[tr->task];
      if (d.find(e.task) == std::string::npos) d += (d.empty() ? "" : " ") + e.task;
    }
  }
  std::vector<std::pair<std::string, std::string>> reward_docs;
  for (const auto& t : impl->table.tasks)
    reward_docs.emplace_back(t.task, description.count(t.task) ? description[t.task] : t.task);
  impl->reward_docs.Build(reward_docs);
  std::vector<std::pair<std::string, std::string>> store_docs;
  for (const auto& [folded, idx] : impl->by_text) store_docs.emplace_back(folded, impl->entries[idx.front()].task);
  impl->store_docs.Build(store_docs);
  impl->Quantise();
  return EmbeddedInstructor(std::move(impl));
}

Result<EmbeddedInstructor> EmbeddedInstructor::Build(const std::string& store_path, const std::string& dataset_root,
                                                     results::RewardTable rewards, const InstructorOptions& options) {
  std::string root = dataset_root;
  if (root.empty()) {
    DEMIAN_ASSIGN_OR_RETURN(root, StoreDatasetRoot(store_path));
  }
  DEMIAN_ASSIGN_OR_RETURN(auto ds, dataset::Dataset::Open(root));
  DEMIAN_ASSIGN_OR_RETURN(auto corpus, LoadCorpus(store_path, *ds));
  const std::string cache_path = options.embedding_cache.empty() ? store_path + ".embeddings" : options.embedding_cache;
  const bool use_cache = options.embedding_cache != "none";
  EmbeddingMap cache;
  if (use_cache) {
    auto loaded = LoadEmbeddingCache(cache_path, kEmbeddingDim);
    if (loaded.ok()) {
      cache = std::move(*loaded);
    } else {
      spdlog::warn("instructor: ignoring the embedding cache ({}); rebuilding it", loaded.status().message());
    }
  }
  std::vector<IndexEntry> entries;
  EmbeddingMap fresh;  // what the cache should hold now: exactly this index's segments
  size_t computed = 0;
  for (const auto& ep : corpus) {
    if (ep.segments.empty()) continue;
    const auto& seg = ep.segments.front();
    if (seg.captions.empty()) continue;
    std::vector<float> embedding;
    if (auto it = cache.find(seg.segment_id); it != cache.end()) {
      embedding = it->second;
    } else {
      DEMIAN_ASSIGN_OR_RETURN(auto frames, InitialFrames(*ds, ep.episode, seg.from, seg.to, 0, 0, nullptr));
      embedding = EmbedFrames(frames);
      ++computed;
    }
    if (use_cache) fresh[seg.segment_id] = embedding;
    entries.push_back({ep.task, ep.episode, seg.segment_id, seg.captions, std::move(embedding)});
  }
  if (entries.empty()) return Status::InvalidArgument(store_path + ": no annotated segment with an ok caption");
  spdlog::info("instructor: {} segments indexed ({} embedded from frames, {} from {})", entries.size(), computed,
               entries.size() - computed, use_cache ? cache_path : "no cache");
  if (use_cache && (computed > 0 || fresh.size() != cache.size())) {
    Status saved = SaveEmbeddingCache(cache_path, kEmbeddingDim, fresh);
    if (!saved.ok()) spdlog::warn("instructor: cannot write the embedding cache: {}", saved.message());
  }
  return FromEntries(std::move(entries), std::move(rewards), options);
}

Result<Answer> EmbeddedInstructor::Ask(const std::string& task, const std::vector<Image>& images,
                                       const Exclusion& ex) const {
  for (const auto& im : images)
    if (!ValidImage(im)) return Status::InvalidArgument("instructor image is empty or its size does not match width x height");
  return AskEmbedded(task, EmbedFrames(images), ex);
}

Result<Answer> EmbeddedInstructor::AskEmbedded(const std::string& task, const std::vector<float>& q,
                                               const Exclusion& ex) const {
  const Impl& m = *impl_;
  if (FoldTask(task).empty()) return Status::InvalidArgument("the task description is empty");
  if (m.table.tasks.empty()) return Status::NotFound("the reward table holds no task");
  Answer a;
  const results::TaskRewards* row = m.matcher.Match(task);
  std::string hidden;
  if (row && ex.task_rewards) {
    hidden = row->task;
    row = nullptr;
  }
  std::string how;
  if (row) {
    how = "task '" + row->task + "' is in the reward table";
  } else {
    row = m.NearestTask(task, hidden, &a.task_similarity);
    if (!row) {
      a.task_similarity = 0;
      a.reason = "abstain: no known task shares a word with '" + task + "'";
      return a;
    }
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.3f", a.task_similarity);
    how = "unseen task; nearest known task '" + row->task + "' (TF-IDF cosine " + buf + ")";
  }
  a.reward_task = row->task;
  if (row->abstain) {
    a.reason = how + "; every aspect is below the baseline there: abstain";
    return a;
  }
  // Candidate aspects in preference order: the chosen one first, then the rest by w.
  std::vector<std::pair<results::Ratio, std::string>> by_w;
  for (const auto& asp : results::kAspects)
    if (auto it = row->aspects.find(std::string(asp)); it != row->aspects.end()) by_w.emplace_back(it->second, asp);
  std::stable_sort(by_w.begin(), by_w.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
  if (by_w.empty()) {
    a.reason = how + "; it has no aspect rewards: abstain";
    return a;
  }
  std::vector<std::string> order;
  std::string choice_how = "argmax w";
  if (m.options.sample) {
    DEMIAN_ASSIGN_OR_RETURN(auto d, Distribution(*row, m.options.target));
    std::mt19937_64 rng(Fnv1a64(FoldTask(task), m.options.seed));
    order.push_back(SampleAspect(d, rng));
    choice_how = "sampled from the softmax";
  }
  for (const auto& [w, asp] : by_w)
    if (std::find(order.begin(), order.end(), asp) == order.end()) order.push_back(asp);

  // Caption pool: segments of this very task text when it has any (and is not being treated as
  // unseen), else the segments of the reward row's task (minus this text when it is unseen).
  const std::string folded = FoldTask(task);
  for (size_t k = 0; k < order.size(); ++k) {
    const std::string& asp = order[k];
    double sim = 0;
    long best = -1;
    if (!ex.task_rewards) best = m.Nearest(m.Pool(m.text_aspect, folded, asp), q, ex.episode, "", &sim);
    if (best < 0)
      best = m.Nearest(m.Pool(m.reward_aspect, row->task, asp), q, ex.episode, ex.task_rewards ? folded : "", &sim);
    if (best < 0) continue;
    const auto& e = m.entries[best];
    a.aspect = asp;
    a.text = e.captions.at(asp);
    a.segment_id = e.segment_id;
    a.episode = e.episode;
    a.image_similarity = sim;
    char buf[200];
    std::snprintf(buf, sizeof buf, "; aspect %s (%s, w = %.3f%s); caption of episode %lld (frame cosine %.3f%s)",
                  asp.c_str(), choice_how.c_str(), row->aspects.at(asp).ToDouble(),
                  k == 0 ? "" : ", preferred aspects have no caption", static_cast<long long>(e.episode), sim,
                  q.empty() ? ", no query frames" : "");
    a.reason = how + buf;
    return a;
  }
  a.reason = how + "; no indexed segment of the task has a caption of any rewarded aspect: abstain";
  return a;
}

Result<Answer> EmbeddedInstructor::AskFixed(const std::string& task, const std::vector<Image>& images,
                                            const std::string& aspect) const {
  const Impl& m = *impl_;
  if (!results::IsAspect(aspect)) return Status::InvalidArgument("unknown aspect '" + aspect + "'");
  for (const auto& im : images)
    if (!ValidImage(im)) return Status::InvalidArgument("instructor image is empty or its size does not match width x height");
  if (FoldTask(task).empty()) return Status::InvalidArgument("the task description is empty");
  auto q = EmbedFrames(images);
  Answer a;
  a.aspect = aspect;
  const std::vector<uint32_t>* pool = nullptr;
  std::string how;
  if (m.by_text.count(FoldTask(task))) {
    pool = m.Pool(m.text_aspect, FoldTask(task), aspect);
    how = "task found in the store";
  } else {
    const results::TaskRewards* row = m.matcher.Match(task);
    if (!row) row = m.NearestTask(task, "", &a.task_similarity);
    if (row) pool = m.Pool(m.reward_aspect, row->task, aspect);
    how = row ? "task resolved to '" + row->task + "'" : "no similar task";
    if (row) a.reward_task = row->task;
    if (!pool) {
      // No reward row covers it (fixed and random run without rewards): the store's nearest
      // task by text.
      if (const std::string* folded = m.store_docs.Nearest(task, "", &a.task_similarity)) {
        pool = m.Pool(m.text_aspect, *folded, aspect);
        how = "task resolved to the store's '" + m.entries[m.by_text.at(*folded).front()].task + "'";
      }
    }
  }
  double sim = 0;
  long best = m.Nearest(pool, q, -1, "", &sim);
  if (best < 0) {
    a.aspect.clear();
    a.reason = how + "; no segment has a caption of " + aspect + ": nothing to inject";
    return a;
  }
  const auto& e = m.entries[best];
  a.text = e.captions.at(aspect);
  a.segment_id = e.segment_id;
  a.episode = e.episode;
  a.image_similarity = sim;
  a.reason = how + "; fixed aspect " + aspect + " from episode " + std::to_string(e.episode);
  return a;
}

nlohmann::json EvaluationReport::ToJson() const {
  auto frac = [](int64_t a, int64_t b) { return b > 0 ? nlohmann::json(static_cast<double>(a) / b) : nlohmann::json(); };
  return {{"queries", queries},
          {"oracle_agreement", frac(oracle_agree, queries)},
          {"oracle_agree", oracle_agree},
          {"abstained", abstained},
          {"abstain_precision", frac(abstained_correctly, abstained)},
          {"abstain_recall", frac(abstained_correctly, should_abstain)},
          {"unseen_task_oracle_agreement", frac(unseen_oracle_agree, queries)},
          {"latency_ms", {{"p50", latency_p50_ms}, {"p99", latency_p99_ms}}}};
}

Result<EvaluationReport> Evaluate(const EmbeddedInstructor& instructor) {
  EvaluationReport r;
  std::vector<double> lat;
  auto condition = [](const Answer& a) { return a.text ? a.aspect : std::string("baseline"); };
  for (const auto& e : instructor.entries()) {
    const auto* row = instructor.MatchedRewards(e.task);
    if (!row) continue;
    r.queries++;
    auto t0 = std::chrono::steady_clock::now();
    DEMIAN_ASSIGN_OR_RETURN(auto a, instructor.AskEmbedded(e.task, e.embedding, {e.episode, false}));
    lat.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    const auto& oracle = row->oracle;
    if (std::find(oracle.begin(), oracle.end(), condition(a)) != oracle.end()) r.oracle_agree++;
    if (!a.text) {
      r.abstained++;
      if (row->abstain) r.abstained_correctly++;
    } else {
      r.caption_same_task++;
    }
    if (row->abstain) r.should_abstain++;
    DEMIAN_ASSIGN_OR_RETURN(auto u, instructor.AskEmbedded(e.task, e.embedding, {e.episode, true}));
    if (std::find(oracle.begin(), oracle.end(), condition(u)) != oracle.end()) r.unseen_oracle_agree++;
  }
  if (r.queries == 0) return Status::InvalidArgument("no indexed episode has a task in the reward table");
  std::sort(lat.begin(), lat.end());
  r.latency_p50_ms = lat[lat.size() / 2];
  r.latency_p99_ms = lat[std::min(lat.size() - 1, static_cast<size_t>(std::ceil(lat.size() * 0.99)) - 1)];
  return r;
}

}  // namespace demian::instruct
