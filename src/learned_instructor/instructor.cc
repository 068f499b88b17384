// The learned instructor: data, model, training and decoding (see learned_instructor/instructor.h).
#include "learned_instructor/instructor.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <sstream>

#include "backend/reply.h"
#include "learn/demos.h"
#include "learn/nn.h"
#include "learn/runtime.h"
#include "learn/train_io.h"
#include "learn/vocab.h"
#include "video/frames.h"

namespace demian::learned_instructor {

namespace fs = std::filesystem;
namespace F = torch::nn::functional;

// What this model shares with the VLA (src/learn/): its image encoder and decoder layers
// (learn/nn.h), the vocabulary (learn/vocab.h), image shrinking (learn/demos.h), the LibTorch
// thread set-up (learn/runtime.h) and the checkpoint files and schedule (learn/train_io.h).
using learn::ConfigureThreads;
using learn::DownscaleImage;
using learn::ImageEncoder;
using learn::ImageEncoderOptions;
using learn::LatestStepDir;
using learn::Layer;
using learn::LayerForward;
using learn::LayerImpl;
using learn::PrepareCheckpointDir;
using learn::ReadJson;
using learn::ResolveThreads;
using learn::SaveCheckpoint;
using learn::StepName;
using learn::Vocab;
using learn::WarmupCosine;
using learn::Words;

namespace {

constexpr const char* kFormat = "demian-instructor/1";
constexpr size_t kMaxAnswerChars = 600;  // serve::kMaxAnnotationChars (serve/instructor_reply.h)

bool IsAsciiAlnum(unsigned char c) { return c < 128 && std::isalnum(c); }

}  // namespace

#define DEMIAN_INSTRUCTOR_FIELDS(X) \
  X(image_size) X(image_grid) X(frames) X(task_tokens) X(caption_tokens) X(width) X(layers) X(heads) X(vocab_size)

nlohmann::json InstructorConfig::ToJson() const {
  nlohmann::json j;
#define X(f) j[#f] = f;
  DEMIAN_INSTRUCTOR_FIELDS(X)
#undef X
  return j;
}

Result<InstructorConfig> InstructorConfig::FromJson(const nlohmann::json& j) {
  InstructorConfig c;
  if (!j.is_object()) return Status::Corrupt("instructor config: not a JSON object");
#define X(f)                                                                               \
  if (!j.contains(#f) || !j[#f].is_number_integer())                                       \
    return Status::Corrupt("instructor config: field '" #f "' missing or not an integer"); \
  c.f = j[#f].get<int>();
  DEMIAN_INSTRUCTOR_FIELDS(X)
#undef X
  Status s = c.Validate();
  if (!s.ok()) return Status::Corrupt("instructor config: " + s.message());
  return c;
}
#undef DEMIAN_INSTRUCTOR_FIELDS

Status InstructorConfig::Validate() const {
  auto bad = [](const char* f, int v) {
    return Status::InvalidArgument(std::string(f) + " out of range (" + std::to_string(v) + ")");
  };
  if (image_size < 8 || image_size > 256) return bad("image_size", image_size);
  if (image_grid < 1 || image_grid > image_size / 8) return bad("image_grid", image_grid);
  if (frames < 1 || frames > 3) return bad("frames", frames);
  if (task_tokens < 1 || task_tokens > 256) return bad("task_tokens", task_tokens);
  if (caption_tokens < 2 || caption_tokens > 512) return bad("caption_tokens", caption_tokens);
  if (width < 8 || width > 2048) return bad("width", width);
  if (heads < 1 || width % heads != 0) return bad("heads", heads);
  if (layers < 1 || layers > 24) return bad("layers", layers);
  if (vocab_size != 0 && vocab_size < Vocab::kReserved) return bad("vocab_size", vocab_size);
  return Status::Ok();
}

std::vector<std::string> CaptionPieces(const std::string& text) {
  std::vector<std::string> out;
  bool space = true;
  size_t i = 0;
  while (i < text.size()) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (std::isspace(c) && c < 128) {
      space = true;
      ++i;
      continue;
    }
    size_t j = i + 1;
    if (IsAsciiAlnum(c)) {
      while (j < text.size() && IsAsciiAlnum(static_cast<unsigned char>(text[j]))) ++j;
    } else if (c >= 0x80) {
      while (j < text.size() && (static_cast<unsigned char>(text[j]) & 0xC0) == 0x80) ++j;  // continuation bytes
    }
    out.push_back((space ? " " : "") + text.substr(i, j - i));
    space = false;
    i = j;
  }
  return out;
}

std::string JoinPieces(const std::vector<std::string>& pieces) {
  std::string s;
  for (const auto& p : pieces) s += p;
  return std::string(backend::Trim(s));
}

// --- data ------------------------------------------------------------------------------------

namespace {

Result<std::string> ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path.string() + ": missing");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Result<std::vector<std::string>> JsonLines(const fs::path& path) {
  DEMIAN_ASSIGN_OR_RETURN(std::string text, ReadBytes(path));
  std::vector<std::string> lines;
  std::stringstream ss(text);
  std::string line;
  while (std::getline(ss, line))
    if (!backend::Trim(line).empty()) lines.push_back(line);
  return lines;
}

// The image paths and the text of an OpenAI-style user turn's content parts.
Status ParseUserParts(const nlohmann::json& content, const fs::path& dir, InstructorExample& ex) {
  if (!content.is_array()) return Status::Corrupt("user content is not a list of parts");
  for (const auto& p : content) {
    const std::string type = p.is_object() ? p.value("type", "") : "";
    if (type == "text" && p.contains("text") && p["text"].is_string()) {
      ex.task = p["text"].get<std::string>();
    } else if (type == "image_url" && p.contains("image_url") && p["image_url"].is_object() &&
               p["image_url"].contains("url") && p["image_url"]["url"].is_string()) {
      ex.images.push_back((dir / p["image_url"]["url"].get<std::string>()).string());
    }
  }
  if (ex.task.empty()) return Status::Corrupt("user turn without a task text");
  return Status::Ok();
}

std::string AssistantText(const nlohmann::json& turns) {
  if (!turns.is_array() || turns.empty() || !turns[0].is_object() || !turns[0].contains("content")) return "";
  const auto& c = turns[0]["content"];
  if (c.is_string()) return c.get<std::string>();
  std::string s;
  if (c.is_array())
    for (const auto& p : c)
      if (p.is_object() && p.value("type", "") == "text" && p.contains("text") && p["text"].is_string())
        s += p["text"].get<std::string>();
  return s;
}

}  // namespace

Result<Image> ReadImageFile(const std::string& path) {
  DEMIAN_ASSIGN_OR_RETURN(std::string bytes, ReadBytes(path));
  Result<Image> img = bytes.size() >= 8 && bytes.compare(1, 3, "PNG") == 0
                          ? video::DecodePng(bytes.data(), bytes.size())
                          : video::DecodeJpeg(bytes.data(), bytes.size());
  if (!img.ok()) return img.status().WithContext(path);
  return img;
}

Result<std::vector<InstructorExample>> ReadInstructorExamples(const std::string& dir_str, bool dpo) {
  const fs::path dir = dir_str;
  const fs::path file = dir / (dpo ? "dpo_trl.jsonl" : "messages.jsonl");
  DEMIAN_ASSIGN_OR_RETURN(auto lines, JsonLines(file));
  std::vector<InstructorExample> out;
  for (size_t n = 0; n < lines.size(); ++n) {
    const std::string where = file.string() + ":" + std::to_string(n + 1);
    auto j = nlohmann::json::parse(lines[n], nullptr, false);
    if (j.is_discarded() || !j.is_object()) return Status::Corrupt(where + ": not a JSON object");
    InstructorExample ex;
    if (!dpo) {
      if (!j.contains("messages") || !j["messages"].is_array() || j["messages"].size() < 2)
        return Status::Corrupt(where + ": 'messages' is not a user and an assistant turn");
      const auto& m = j["messages"];
      Status s = ParseUserParts(m[0].value("content", nlohmann::json()), dir, ex);
      if (!s.ok()) return s.WithContext(where);
      const auto& a = m[1].value("content", nlohmann::json(""));
      ex.target = a.is_string() ? a.get<std::string>() : AssistantText(nlohmann::json::array({m[1]}));
    } else {
      if (!j.contains("prompt") || !j["prompt"].is_array() || j["prompt"].empty() || !j.contains("images"))
        return Status::Corrupt(where + ": not a TRL preference row (prompt, chosen, rejected, images)");
      for (const auto& p : j["prompt"][0].value("content", nlohmann::json::array()))
        if (p.is_object() && p.value("type", "") == "text") ex.task = p.value("text", "");
      for (const auto& im : j["images"])
        if (im.is_string()) ex.images.push_back((dir / im.get<std::string>()).string());
      if (ex.task.empty()) return Status::Corrupt(where + ": prompt without a task text");
      ex.target = AssistantText(j.value("chosen", nlohmann::json()));
      ex.rejected = AssistantText(j.value("rejected", nlohmann::json()));
    }
    out.push_back(std::move(ex));
  }
  if (!dpo) {
    if (auto meta = JsonLines(dir / "examples.jsonl"); meta.ok() && meta->size() == out.size()) {
      for (size_t n = 0; n < out.size(); ++n) {
        auto j = nlohmann::json::parse((*meta)[n], nullptr, false);
        if (j.is_object() && j.contains("episode") && j["episode"].is_number_integer())
          out[n].episode = j["episode"].get<int64_t>();
      }
    }
  } else {
    // DPO rows carry no episode; their image names do ("images/ep000012_f...").
    for (auto& ex : out) {
      if (ex.images.empty()) continue;
      const std::string name = fs::path(ex.images[0]).filename().string();
      if (name.rfind("ep", 0) == 0) ex.episode = std::atoll(name.c_str() + 2);
    }
  }
  return out;
}

// --- the model -------------------------------------------------------------------------------

namespace {

class InstructorNetImpl : public torch::nn::Module {
 public:
  explicit InstructorNetImpl(const InstructorConfig& c) : c_(c) {
    const int w = c.width;
    encoder = register_module("encoder", ImageEncoder(ImageEncoderOptions{c.image_size, c.image_grid, w}));
    token_embedding_ = register_module("token_embedding", torch::nn::Embedding(c.vocab_size, w));
    torch::nn::init::normal_(token_embedding_->weight, 0.0, 0.02);
    frame_embedding_ = register_parameter("frame_embedding", torch::randn({c.frames, w}) * 0.02);
    text_position_ =
        register_parameter("text_position", torch::randn({2 + c.task_tokens + c.caption_tokens, w}) * 0.02);
    segment_embedding_ = register_parameter("segment_embedding", torch::randn({3, w}) * 0.02);
    layers_ = register_module("layers", torch::nn::ModuleList());
    for (int l = 0; l < c.layers; ++l) layers_->push_back(Layer(w, c.heads));
    norm_ = register_module("norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({w})));
  }

  // uint8 [B, frames, S, S, 3] -> [B, frames * grid^2, W].
  torch::Tensor EncodeImages(const torch::Tensor& images) {
    const int64_t b = images.size(0), g2 = c_.image_grid * c_.image_grid, w = c_.width;
    auto t = encoder(images.reshape({b * c_.frames, c_.image_size, c_.image_size, 3}));
    t = t.view({b, c_.frames, g2, w}) + frame_embedding_.view({1, c_.frames, 1, w});
    return t.reshape({b, c_.frames * g2, w}) + segment_embedding_[0];
  }

  // Next-piece logits [B, Lc, V] at every caption input position (task [B, 1 + task_tokens],
  // caption_in [B, Lc] = <bos> + pieces, padded with kPad).
  torch::Tensor Logits(const torch::Tensor& image_tokens, const torch::Tensor& task, const torch::Tensor& caption_in) {
    const int64_t b = task.size(0), lt = task.size(1), lc = caption_in.size(1);
    const int64_t p = image_tokens.size(1) + lt, total = p + lc;
    auto tt = token_embedding_(task) + text_position_.slice(0, 0, lt).unsqueeze(0) + segment_embedding_[1];
    auto ct = token_embedding_(caption_in) + text_position_.slice(0, lt, lt + lc).unsqueeze(0) + segment_embedding_[2];
    auto x = torch::cat({image_tokens, tt, ct}, 1);
    auto valid = torch::cat(
        {torch::ones({b, image_tokens.size(1)}, torch::kBool), task.ne(Vocab::kPad), caption_in.ne(Vocab::kPad)},
        1);  // [B, T]
    auto idx = torch::arange(total, torch::kInt64);
    auto allowed = idx.unsqueeze(1).ge(idx.unsqueeze(0)).logical_or(idx.unsqueeze(0).lt(p));  // [T, T]
    allowed = allowed.unsqueeze(0).logical_and(valid.unsqueeze(1));                           // [B, T, T]
    auto mask = torch::zeros({b, total, total}, torch::kFloat32).masked_fill(allowed.logical_not(), -1e9).unsqueeze(1);
    for (const auto& m : *layers_) x = LayerForward(*m->as<LayerImpl>(), x, mask);
    auto h = norm_(x.slice(1, p, total));
    return torch::matmul(h, token_embedding_->weight.t());
  }

  ImageEncoder encoder{nullptr};

 private:
  InstructorConfig c_;
  torch::nn::Embedding token_embedding_{nullptr};
  torch::Tensor frame_embedding_, text_position_, segment_embedding_;
  torch::nn::ModuleList layers_{nullptr};
  torch::nn::LayerNorm norm_{nullptr};
};
TORCH_MODULE(InstructorNet);

struct Tokens {
  std::vector<int64_t> task;    // 1 + task_tokens
  std::vector<int64_t> input;   // 1 + caption_tokens: <bos> + pieces
  std::vector<int64_t> target;  // 1 + caption_tokens: pieces + <eos>
};

std::vector<int64_t> TaskIds(const Vocab& v, const InstructorConfig& c, const std::string& task) {
  std::vector<int64_t> ids(static_cast<size_t>(1 + c.task_tokens), Vocab::kPad);
  ids[0] = Vocab::kBos;
  auto words = Words(task);
  for (size_t i = 0; i < words.size() && static_cast<int>(i) < c.task_tokens; ++i) ids[i + 1] = v.Id(words[i]);
  return ids;
}

void CaptionIds(const Vocab& v, const InstructorConfig& c, const std::string& text, std::vector<int64_t>& input,
                std::vector<int64_t>& target) {
  input.assign(static_cast<size_t>(1 + c.caption_tokens), Vocab::kPad);
  target.assign(input.size(), Vocab::kPad);
  auto pieces = CaptionPieces(text);
  if (static_cast<int>(pieces.size()) > c.caption_tokens) pieces.resize(static_cast<size_t>(c.caption_tokens));
  input[0] = Vocab::kBos;
  for (size_t i = 0; i < pieces.size(); ++i) {
    input[i + 1] = v.Id(pieces[i]);
    target[i] = input[i + 1];
  }
  target[pieces.size()] = Vocab::kEos;
}

// Frames of one example as uint8 [frames, S, S, 3] (missing frames repeat the last; none = black).
std::vector<uint8_t> FramePixels(const std::vector<Image>& images, const InstructorConfig& c) {
  const size_t per = static_cast<size_t>(c.image_size) * c.image_size * 3;
  std::vector<uint8_t> px(per * static_cast<size_t>(c.frames), 0);
  std::vector<Image> small;
  for (const auto& im : images) {
    if (static_cast<int>(small.size()) == c.frames) break;
    small.push_back(im.width == c.image_size && im.height == c.image_size ? im : DownscaleImage(im, c.image_size));
  }
  for (int k = 0; k < c.frames && !small.empty(); ++k)
    std::memcpy(px.data() + per * k, small[std::min<size_t>(k, small.size() - 1)].rgb.data(), per);
  return px;
}

// Examples in memory, ready to batch.
struct TrainSet {
  std::vector<std::vector<uint8_t>> pixels;  // per example
  std::vector<Tokens> tokens;                // chosen / target
  std::vector<Tokens> rejected;              // dpo
};

Result<TrainSet> LoadTrainSet(const std::vector<InstructorExample>& examples, const Vocab& v, const InstructorConfig& c,
                              bool dpo) {
  TrainSet set;
  std::map<std::string, std::vector<uint8_t>> cache;  // DPO pairs share their frames
  for (const auto& ex : examples) {
    std::string key;
    for (const auto& p : ex.images) key += p + "\n";
    auto it = cache.find(key);
    if (it == cache.end()) {
      std::vector<Image> images;
      for (const auto& p : ex.images) {
        DEMIAN_ASSIGN_OR_RETURN(auto im, ReadImageFile(p));
        images.push_back(std::move(im));
      }
      it = cache.emplace(key, FramePixels(images, c)).first;
    }
    set.pixels.push_back(it->second);
    Tokens t;
    t.task = TaskIds(v, c, ex.task);
    CaptionIds(v, c, ex.target, t.input, t.target);
    if (dpo) {
      Tokens r;
      r.task = t.task;
      CaptionIds(v, c, ex.rejected, r.input, r.target);
      set.rejected.push_back(std::move(r));
    }
    set.tokens.push_back(std::move(t));
  }
  return set;
}

struct TensorBatch {
  torch::Tensor images, task, input, target, r_input, r_target;
};

TensorBatch MakeBatch(const TrainSet& set, const InstructorConfig& c, const std::vector<size_t>& rows, bool dpo) {
  const int64_t b = static_cast<int64_t>(rows.size()), s = c.image_size, lc = 1 + c.caption_tokens;
  TensorBatch out;
  out.images = torch::empty({b, c.frames, s, s, 3}, torch::kUInt8);
  out.task = torch::empty({b, 1 + c.task_tokens}, torch::kInt64);
  out.input = torch::empty({b, lc}, torch::kInt64);
  out.target = torch::empty({b, lc}, torch::kInt64);
  if (dpo) {
    out.r_input = torch::empty({b, lc}, torch::kInt64);
    out.r_target = torch::empty({b, lc}, torch::kInt64);
  }
  const size_t per = set.pixels[0].size();
  for (int64_t i = 0; i < b; ++i) {
    const size_t r = rows[static_cast<size_t>(i)];
    std::memcpy(out.images.data_ptr<uint8_t>() + per * i, set.pixels[r].data(), per);
    const Tokens& t = set.tokens[r];
    std::copy(t.task.begin(), t.task.end(), out.task.data_ptr<int64_t>() + i * (1 + c.task_tokens));
    std::copy(t.input.begin(), t.input.end(), out.input.data_ptr<int64_t>() + i * lc);
    std::copy(t.target.begin(), t.target.end(), out.target.data_ptr<int64_t>() + i * lc);
    if (dpo) {
      const Tokens& rj = set.rejected[r];
      std::copy(rj.input.begin(), rj.input.end(), out.r_input.data_ptr<int64_t>() + i * lc);
      std::copy(rj.target.begin(), rj.target.end(), out.r_target.data_ptr<int64_t>() + i * lc);
    }
  }
  return out;
}

// Sum over the caption of log p(target piece) [B].
torch::Tensor SequenceLogProb(const torch::Tensor& logits, const torch::Tensor& target) {
  auto logp = torch::log_softmax(logits, -1).gather(-1, target.clamp_min(0).unsqueeze(-1)).squeeze(-1);
  return (logp * target.ne(Vocab::kPad).to(torch::kFloat32)).sum(1);
}

torch::Tensor SftLoss(InstructorNet& net, const TensorBatch& b) {
  auto logits = net->Logits(net->EncodeImages(b.images), b.task, b.input);
  return F::cross_entropy(logits.reshape({-1, logits.size(-1)}), b.target.reshape({-1}),
                          F::CrossEntropyFuncOptions().ignore_index(Vocab::kPad));
}

torch::Tensor DpoLoss(InstructorNet& net, InstructorNet& ref, const TensorBatch& b, double beta) {
  auto img = net->EncodeImages(b.images);
  auto pc = SequenceLogProb(net->Logits(img, b.task, b.input), b.target);
  auto pr = SequenceLogProb(net->Logits(img, b.task, b.r_input), b.r_target);
  torch::Tensor rc, rr;
  {
    torch::NoGradGuard no_grad;
    auto rimg = ref->EncodeImages(b.images);
    rc = SequenceLogProb(ref->Logits(rimg, b.task, b.input), b.target);
    rr = SequenceLogProb(ref->Logits(rimg, b.task, b.r_input), b.r_target);
  }
  return -F::logsigmoid(beta * ((pc - rc) - (pr - rr))).mean();
}

struct Meta {
  InstructorConfig model;
  Vocab vocab;
  nlohmann::json train;
};

Result<Meta> ReadMeta(const std::string& dir) {
  auto j = ReadJson(fs::path(dir) / "config.json");
  if (!j.ok()) {
    if (j.status().code() == StatusCode::kNotFound)
      return Status::NotFound(dir + ": no instructor checkpoint here (run demian train-instructor --out " + dir + ")");
    return j.status();
  }
  if (!j->is_object() || j->value("format", "") != kFormat)
    return Status::Corrupt(dir + "/config.json: not a learned-instructor config (format " + kFormat + ")");
  Meta m;
  DEMIAN_ASSIGN_OR_RETURN(m.model, InstructorConfig::FromJson((*j)["model"]));
  DEMIAN_ASSIGN_OR_RETURN(m.vocab, Vocab::FromJson((*j)["vocab"]));
  if (m.vocab.size() != m.model.vocab_size)
    return Status::Corrupt(dir + "/config.json: vocabulary size differs from the model's");
  m.train = j->value("train", nlohmann::json::object());
  return m;
}

nlohmann::json MetaJson(const Meta& m) {
  return {{"format", kFormat}, {"model", m.model.ToJson()}, {"vocab", m.vocab.ToJson()}, {"train", m.train}};
}

Vocab BuildVocab(const std::vector<InstructorExample>& examples) {
  nlohmann::json words = Vocab().ToJson();
  std::set<std::string> seen(words.begin(), words.end());
  auto add = [&](const std::string& w) {
    if (seen.insert(w).second) words.push_back(w);
  };
  for (const auto& ex : examples) {
    for (const auto& w : Words(ex.task)) add(w);
    for (const auto& p : CaptionPieces(ex.target)) add(p);
    for (const auto& p : CaptionPieces(ex.rejected)) add(p);
  }
  return *Vocab::FromJson(words);
}

Status CheckOptions(const InstructorTrainOptions& o) {
  if (o.sft.empty()) return Status::InvalidArgument("--sft is required");
  if (o.out.empty()) return Status::InvalidArgument("--out is required");
  if (o.recipe != "sampled" && o.recipe != "top1" && o.recipe != "dpo")
    return Status::InvalidArgument("--recipe must be sampled, top1 or dpo (got '" + o.recipe + "')");
  if (o.recipe == "dpo" && o.reference.empty())
    return Status::InvalidArgument(
        "--recipe dpo needs --reference (the SFT checkpoint to start from and compare with)");
  if (!(o.dpo_beta > 0)) return Status::InvalidArgument("--dpo-beta must be positive");
  if (o.steps < 1) return Status::InvalidArgument("--steps must be at least 1");
  if (o.batch < 1 || o.batch > 4096) return Status::InvalidArgument("--batch must be in [1, 4096]");
  if (!(o.lr > 0) || o.lr > 1) return Status::InvalidArgument("--lr must be in (0, 1]");
  if (o.weight_decay < 0 || o.warmup < 0 || o.threads < 0 || o.stop_at < 0 || o.holdout_every < 0)
    return Status::InvalidArgument("--weight-decay, --warmup, --threads, --stop-at and --holdout-every must be >= 0");
  if (o.checkpoint_every < 1 || o.log_every < 1)
    return Status::InvalidArgument("--checkpoint-every and --log-every must be >= 1");
  return Status::Ok();
}

// Episodes held out: per task, every N-th of its distinct episodes in file order (so every task
// with at least N episodes keeps N-1 of every N in training and is evaluated on the rest).
std::set<int64_t> HeldOut(const std::vector<InstructorExample>& examples, int every) {
  std::set<int64_t> out;
  if (every <= 0) return out;
  std::map<std::string, std::vector<int64_t>> order;  // task -> its episodes in file order
  std::set<int64_t> seen;
  for (const auto& ex : examples)
    if (ex.episode >= 0 && seen.insert(ex.episode).second) order[ex.task].push_back(ex.episode);
  for (const auto& [task, episodes] : order)
    for (size_t i = 0; i < episodes.size(); ++i)
      if (static_cast<int>(i % every) == every - 1) out.insert(episodes[i]);
  return out;
}

}  // namespace

Result<InstructorTrainSummary> TrainInstructor(const InstructorTrainOptions& o) {
  DEMIAN_RETURN_IF_ERROR(CheckOptions(o));
  const int threads = ResolveThreads(o.threads);
  ConfigureThreads(threads);
  const auto t0 = std::chrono::steady_clock::now();
  const bool dpo = o.recipe == "dpo";
  DEMIAN_ASSIGN_OR_RETURN(auto all, ReadInstructorExamples(o.sft, dpo));
  const std::set<int64_t> held = HeldOut(all, o.holdout_every);
  std::vector<InstructorExample> examples;
  for (auto& ex : all)
    if (!held.count(ex.episode)) examples.push_back(std::move(ex));
  if (examples.empty()) return Status::InvalidArgument(o.sft + ": no training example (after the hold-out)");

  Meta meta;
  std::string reference_step;
  if (dpo) {
    DEMIAN_ASSIGN_OR_RETURN(Meta ref, ReadMeta(o.reference));
    DEMIAN_ASSIGN_OR_RETURN(reference_step, LatestStepDir(o.reference));
    meta.model = ref.model;
    meta.vocab = ref.vocab;
  } else {
    meta.model = o.model;
    meta.vocab = BuildVocab(examples);
    meta.model.vocab_size = meta.vocab.size();
  }
  DEMIAN_RETURN_IF_ERROR(meta.model.Validate());
  meta.train = {{"sft", fs::absolute(o.sft).lexically_normal().string()},
                {"recipe", o.recipe},
                {"reference", dpo ? fs::absolute(o.reference).lexically_normal().string() : ""},
                {"dpo_beta", o.dpo_beta},
                {"examples", examples.size()},
                {"holdout_every", o.holdout_every},
                {"held_out_episodes", held},
                {"steps", o.steps},
                {"batch", o.batch},
                {"lr", o.lr},
                {"weight_decay", o.weight_decay},
                {"warmup", o.warmup},
                {"seed", o.seed},
                {"threads", threads},
                {"log_every", o.log_every},
                {"checkpoint_every", o.checkpoint_every}};
  const nlohmann::json meta_json = MetaJson(meta);
  const fs::path out = o.out;
  DEMIAN_RETURN_IF_ERROR(PrepareCheckpointDir(out, meta_json));

  InstructorTrainSummary sum;
  sum.examples = static_cast<int64_t>(examples.size());
  sum.held_out = static_cast<int64_t>(held.size());
  sum.vocab = meta.vocab.size();
  DEMIAN_ASSIGN_OR_RETURN(TrainSet set, LoadTrainSet(examples, meta.vocab, meta.model, dpo));
  try {
    torch::manual_seed(o.seed);
    InstructorNet net(meta.model);
    InstructorNet ref{nullptr};
    if (dpo) {
      torch::load(net, (fs::path(reference_step) / "model.pt").string());
      ref = InstructorNet(meta.model);
      torch::load(ref, (fs::path(reference_step) / "model.pt").string());
      ref->eval();
      for (auto& p : ref->parameters()) p.set_requires_grad(false);
    }
    for (const auto& p : net->parameters()) sum.parameters += p.numel();
    torch::optim::AdamW optimizer(net->parameters(),
                                  torch::optim::AdamWOptions(o.lr).betas({0.9, 0.95}).weight_decay(o.weight_decay));
    int64_t start = 0;
    if (auto latest = LatestStepDir(out.string()); latest.ok()) {
      DEMIAN_ASSIGN_OR_RETURN(auto state, ReadJson(fs::path(*latest) / "state.json"));
      torch::load(net, (fs::path(*latest) / "model.pt").string());
      torch::load(optimizer, (fs::path(*latest) / "optimizer.pt").string());
      start = state.value("step", int64_t{0});
      sum.resumed_from = start;
      spdlog::info("resuming from {} (step {})", *latest, start);
    }
    std::ofstream log(out / "train_log.jsonl", std::ios::app);
    double acc = 0;
    int64_t acc_n = 0;
    auto window = std::chrono::steady_clock::now();
    bool first = true;
    net->train();
    const int64_t end = o.stop_at > 0 ? std::min(o.steps, o.stop_at) : o.steps;
    const uint64_t n = set.tokens.size();
    for (int64_t step = start; step < end; ++step) {
      std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(step) * 0xBF58476D1CE4E5B9ull + 1);
      std::vector<size_t> rows(static_cast<size_t>(o.batch));
      for (auto& r : rows) r = static_cast<size_t>(((rng() >> 32) * n) >> 32);
      TensorBatch batch = MakeBatch(set, meta.model, rows, dpo);
      const double lr = WarmupCosine(o.lr, o.warmup, o.steps, step);
      for (auto& group : optimizer.param_groups()) static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
      torch::Tensor loss = dpo ? DpoLoss(net, ref, batch, o.dpo_beta) : SftLoss(net, batch);
      optimizer.zero_grad();
      loss.backward();
      torch::nn::utils::clip_grad_norm_(net->parameters(), 1.0);
      optimizer.step();
      acc += loss.item<double>();
      ++acc_n;
      const int64_t done = step + 1;
      if (done % o.log_every == 0 || done == end) {
        auto now = std::chrono::steady_clock::now();
        const double dt = std::chrono::duration<double>(now - window).count();
        InstructorProgress p{done, o.steps, acc / acc_n, lr, dt > 0 ? acc_n / dt : 0};
        if (first) sum.first_loss = p.loss;
        first = false;
        sum.last_loss = p.loss;
        log << nlohmann::json{{"step", p.step}, {"loss", p.loss}, {"lr", p.lr}, {"steps_per_s", p.steps_per_s}}.dump()
            << "\n";
        log.flush();
        if (o.on_progress) o.on_progress(p);
        acc = 0;
        acc_n = 0;
        window = now;
      }
      if (done % o.checkpoint_every == 0 || done == end) {
        DEMIAN_RETURN_IF_ERROR(
            SaveCheckpoint(out, done, net.ptr(), optimizer, {{"step", done}, {"loss", sum.last_loss}}));
        sum.checkpoint = (out / StepName(done)).string();
      }
    }
    sum.steps = std::max(start, end);
    if (sum.checkpoint.empty())
      if (auto latest = LatestStepDir(out.string()); latest.ok()) sum.checkpoint = *latest;
  } catch (const std::exception& e) {
    return Status::Internal(std::string("LibTorch: ") + e.what());
  }
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return sum;
}

// --- inference -------------------------------------------------------------------------------

struct LearnedInstructor::Impl {
  Meta meta;
  InstructorOptions options;
  InstructorNet net{nullptr};
  int64_t step = 0;
  std::mutex mu;
};

LearnedInstructor::LearnedInstructor(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
LearnedInstructor::~LearnedInstructor() = default;
const InstructorConfig& LearnedInstructor::config() const { return impl_->meta.model; }
int64_t LearnedInstructor::step() const { return impl_->step; }
const nlohmann::json& LearnedInstructor::train_info() const { return impl_->meta.train; }

Result<std::unique_ptr<LearnedInstructor>> LearnedInstructor::Load(const std::string& dir, const InstructorOptions& o) {
  ConfigureThreads(o.threads);
  auto impl = std::make_unique<Impl>();
  impl->options = o;
  DEMIAN_ASSIGN_OR_RETURN(impl->meta, ReadMeta(dir));
  DEMIAN_ASSIGN_OR_RETURN(std::string step_dir, LatestStepDir(dir));
  try {
    impl->net = InstructorNet(impl->meta.model);
    torch::load(impl->net, (fs::path(step_dir) / "model.pt").string());
    impl->net->eval();
  } catch (const std::exception& e) {
    return Status::Corrupt(step_dir + "/model.pt: the weights do not fit config.json: " + e.what());
  }
  if (auto state = ReadJson(fs::path(step_dir) / "state.json"); state.ok())
    impl->step = state->value("step", int64_t{0});
  return std::unique_ptr<LearnedInstructor>(new LearnedInstructor(std::move(impl)));
}

Result<Generation> LearnedInstructor::Answer(const std::string& task, const std::vector<Image>& images,
                                             double temperature, uint64_t seed) {
  for (const auto& im : images)
    if (im.width <= 0 || im.height <= 0 || im.rgb.size() != static_cast<size_t>(im.width) * im.height * 3)
      return Status::InvalidArgument("an image's size does not match its pixels");
  const auto start = std::chrono::steady_clock::now();
  const auto& c = impl_->meta.model;
  const Vocab& v = impl_->meta.vocab;
  if (temperature < 0) temperature = impl_->options.temperature;
  std::mt19937_64 rng(seed ^ impl_->options.seed);
  std::vector<uint8_t> px = FramePixels(images, c);
  std::lock_guard lock(impl_->mu);
  Generation g;
  try {
    torch::NoGradGuard no_grad;
    auto img_t = torch::from_blob(px.data(), {1, c.frames, c.image_size, c.image_size, 3}, torch::kUInt8);
    auto task_ids = TaskIds(v, c, task);
    auto task_t = torch::tensor(task_ids, torch::kInt64).unsqueeze(0);
    g.prompt_tokens =
        c.frames * c.image_grid * c.image_grid +
        static_cast<int>(std::count_if(task_ids.begin(), task_ids.end(), [](int64_t t) { return t != Vocab::kPad; }));
    auto image_tokens = impl_->net->EncodeImages(img_t);
    std::vector<int64_t> input = {Vocab::kBos};
    std::vector<std::string> pieces;
    for (int k = 0; k < c.caption_tokens; ++k) {
      auto logits = impl_->net->Logits(image_tokens, task_t, torch::tensor(input, torch::kInt64).unsqueeze(0));
      auto last = logits[0][static_cast<int64_t>(input.size()) - 1].clone();
      for (int banned : {Vocab::kPad, Vocab::kUnk, Vocab::kBos}) last[banned] = -1e9;
      int64_t id;
      if (temperature <= 0) {
        id = last.argmax().item<int64_t>();
      } else {
        auto p = torch::softmax(last / temperature, 0).contiguous();
        const float* pp = p.data_ptr<float>();
        double u = std::uniform_real_distribution<double>(0.0, 1.0)(rng), cum = 0;
        id = p.size(0) - 1;
        for (int64_t i = 0; i < p.size(0); ++i) {
          cum += pp[i];
          if (u < cum) {
            id = i;
            break;
          }
        }
      }
      ++g.completion_tokens;
      if (id == Vocab::kEos) break;
      pieces.push_back(v.Word(static_cast<int>(id)));
      const std::string text = JoinPieces(pieces);
      if (backend::CountSentences(text) > 2 || text.size() > kMaxAnswerChars) {
        pieces.pop_back();  // the two-sentence cap: stop before the third sentence
        break;
      }
      input.push_back(id);
    }
    g.text = JoinPieces(pieces);
  } catch (const std::exception& e) {
    return Status::Internal(std::string("LibTorch: ") + e.what());
  }
  g.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return g;
}

}  // namespace demian::learned_instructor
