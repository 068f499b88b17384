#include "rollout/protocol.h"

#include <cmath>
#include <cstring>

#include "serve/openpi_codec.h"

namespace demian::rollout {

using serve::Packer;

namespace {

void PackImage(Packer& pk, std::string_view key, const Image& im) {
  serve::PackStr(pk, key);
  serve::PackNdArray(pk, "|u1", {im.height, im.width, 3},
                     std::string_view(reinterpret_cast<const char*>(im.rgb.data()), im.rgb.size()));
}

void PackFloats(Packer& pk, std::string_view key, const float* v, size_t n) {
  serve::PackStr(pk, key);
  serve::PackNdArray(pk, "<f4", {static_cast<int64_t>(n)}, std::string_view(reinterpret_cast<const char*>(v), n * 4));
}

Result<std::vector<float>> FloatVector(std::string_view frame, const std::vector<serve::MapEntry>& entries,
                                       std::string_view key) {
  int i = serve::FindKey(frame, entries, key);
  if (i < 0) return std::vector<float>{};
  auto a = serve::DecodeNdArray(entries[i].value.In(frame));
  if (!a.ok()) return Status::InvalidArgument(std::string(key) + ": " + a.status().message());
  if (a->dtype.find('b') != std::string::npos || serve::DtypeItemSize(a->dtype) == 0)
    return Status::InvalidArgument(std::string(key) + ": dtype " + a->dtype + " is not numeric");
  std::vector<float> out(static_cast<size_t>(a->elements()));
  for (int64_t k = 0; k < a->elements(); ++k) out[k] = static_cast<float>(serve::NdArrayElement(*a, k));
  return out;
}

}  // namespace

std::string EncodeObservation(const Observation& o) {
  msgpack::sbuffer buf(64 * 1024);
  Packer pk(buf);
  uint32_t n = 2 + (o.front ? 1 : 0) + (o.wrist ? 1 : 0) + (o.privileged.empty() ? 0 : 1) + (o.subgoal_done ? 1 : 0) +
               (o.attention ? 1 : 0);
  pk.pack_map(n);
  if (o.front) PackImage(pk, kImageKey, *o.front);
  if (o.wrist) PackImage(pk, kWristImageKey, *o.wrist);
  PackFloats(pk, kStateKey, o.state.data(), o.state.size());
  serve::PackStr(pk, kPromptKey);
  serve::PackStr(pk, o.prompt);
  if (!o.privileged.empty()) PackFloats(pk, kPrivilegedKey, o.privileged.data(), o.privileged.size());
  if (o.subgoal_done) {
    serve::PackStr(pk, kSubgoalDoneKey);
    pk.pack(*o.subgoal_done);
  }
  if (o.attention) {
    serve::PackStr(pk, kAttentionKey);
    pk.pack(true);
  }
  return std::string(buf.data(), buf.size());
}

Result<ObservationView> ParseObservation(std::string_view frame) {
  DEMIAN_ASSIGN_OR_RETURN(auto entries, serve::ScanMap(frame));
  ObservationView v;
  int p = serve::FindKey(frame, entries, kPromptKey);
  if (p < 0) return Status::InvalidArgument("the observation has no \"prompt\"");
  auto prompt = serve::DecodeStr(entries[p].value.In(frame));
  if (!prompt.ok()) return Status::InvalidArgument("\"prompt\" is not a string");
  v.prompt = std::string(*prompt);
  DEMIAN_ASSIGN_OR_RETURN(v.state, FloatVector(frame, entries, kStateKey));
  DEMIAN_ASSIGN_OR_RETURN(v.privileged, FloatVector(frame, entries, kPrivilegedKey));
  return v;
}

Result<std::vector<Action>> DecodeActions(std::string_view reply) {
  DEMIAN_ASSIGN_OR_RETURN(auto entries, serve::ScanMap(reply));
  int i = serve::FindKey(reply, entries, kActionsKey);
  if (i < 0) return Status::InvalidArgument("the policy's reply has no \"actions\"");
  auto a = serve::DecodeNdArray(entries[i].value.In(reply));
  if (!a.ok()) return Status::InvalidArgument("\"actions\": " + a.status().message());
  if (a->shape.size() != 2 || a->shape[0] < 1 || a->shape[1] < kActionDim)
    return Status::InvalidArgument("\"actions\" must be [horizon >= 1, action_dim >= 4]; got " +
                                   std::to_string(a->shape.size()) + "-D");
  if (a->dtype.find('f') == std::string::npos)
    return Status::InvalidArgument("\"actions\" dtype " + a->dtype + " is not a float dtype");
  const int64_t rows = a->shape[0], cols = a->shape[1];
  std::vector<Action> out(static_cast<size_t>(rows));
  for (int64_t r = 0; r < rows; ++r) {
    double v[kActionDim];
    for (int c = 0; c < kActionDim; ++c) {
      v[c] = serve::NdArrayElement(*a, r * cols + c);
      if (!std::isfinite(v[c])) return Status::InvalidArgument("\"actions\" row " + std::to_string(r) + " is not finite");
    }
    out[r].target = {v[0], v[1], v[2]};
    out[r].gripper = v[3];
  }
  return out;
}

std::string EncodeActions(const std::vector<Action>& actions, std::optional<bool> done,
                          const std::optional<std::string>& echo) {
  msgpack::sbuffer buf;
  Packer pk(buf);
  pk.pack_map(1 + (done ? 1 : 0) + (echo ? 1 : 0));
  std::vector<float> flat;
  for (const auto& a : actions) {
    for (double t : a.target) flat.push_back(static_cast<float>(t));
    flat.push_back(static_cast<float>(a.gripper));
  }
  serve::PackStr(pk, kActionsKey);
  serve::PackNdArray(pk, "<f4", {static_cast<int64_t>(actions.size()), kActionDim},
                     std::string_view(reinterpret_cast<const char*>(flat.data()), flat.size() * 4));
  if (done) {
    serve::PackStr(pk, kDoneKey);
    serve::PackNpFloat64(pk, *done ? 1.0 : 0.0);
  }
  if (echo) {
    serve::PackStr(pk, kEchoKey);
    serve::PackStr(pk, *echo);
  }
  return std::string(buf.data(), buf.size());
}

Result<std::optional<AttentionReply>> DecodeAttention(std::string_view reply) {
  DEMIAN_ASSIGN_OR_RETURN(auto entries, serve::ScanMap(reply));
  int i = serve::FindKey(reply, entries, kAttentionKey);
  if (i < 0) return std::optional<AttentionReply>();
  const std::string_view value = entries[i].value.In(reply);
  auto fields = serve::ScanMap(value);
  if (!fields.ok()) return Status::InvalidArgument("\"demian/attention\" is not a map");
  AttentionReply a;
  auto strings = [&](std::string_view key, std::vector<std::string>* out) -> Status {
    int k = serve::FindKey(value, *fields, key);
    if (k < 0) return Status::InvalidArgument("\"demian/attention\" has no \"" + std::string(key) + "\"");
    try {
      msgpack::object_handle h = msgpack::unpack((*fields)[k].value.In(value).data(), (*fields)[k].value.In(value).size());
      *out = h.get().as<std::vector<std::string>>();
    } catch (const std::exception&) {
      return Status::InvalidArgument("\"demian/attention\" " + std::string(key) + " is not a list of strings");
    }
    return Status::Ok();
  };
  auto integer = [&](std::string_view key, int* out) -> Status {
    int k = serve::FindKey(value, *fields, key);
    if (k < 0) return Status::InvalidArgument("\"demian/attention\" has no \"" + std::string(key) + "\"");
    auto v = serve::DecodeScalar((*fields)[k].value.In(value));
    if (!v.ok() || *v < 1 || *v > 1024 || *v != std::floor(*v))
      return Status::InvalidArgument("\"demian/attention\" " + std::string(key) + " is not a positive integer");
    *out = static_cast<int>(*v);
    return Status::Ok();
  };
  DEMIAN_RETURN_IF_ERROR(strings("tokens", &a.tokens));
  DEMIAN_RETURN_IF_ERROR(strings("kinds", &a.kinds));
  DEMIAN_RETURN_IF_ERROR(integer("layers", &a.layers));
  DEMIAN_RETURN_IF_ERROR(integer("heads", &a.heads));
  DEMIAN_ASSIGN_OR_RETURN(a.mean, FloatVector(value, *fields, "mean"));
  DEMIAN_ASSIGN_OR_RETURN(a.per_head, FloatVector(value, *fields, "per_head"));
  const size_t n = a.tokens.size();
  if (a.kinds.size() != n || a.mean.size() != n ||
      a.per_head.size() != static_cast<size_t>(a.layers) * static_cast<size_t>(a.heads) * n)
    return Status::InvalidArgument("\"demian/attention\" sizes disagree: " + std::to_string(n) + " tokens, " +
                                   std::to_string(a.kinds.size()) + " kinds, " + std::to_string(a.mean.size()) +
                                   " means, " + std::to_string(a.per_head.size()) + " per-head values for " +
                                   std::to_string(a.layers) + " layers x " + std::to_string(a.heads) + " heads");
  return std::optional<AttentionReply>(std::move(a));
}

std::optional<std::string> EchoedPrompt(std::string_view reply) {
  auto entries = serve::ScanMap(reply);
  if (!entries.ok()) return std::nullopt;
  for (std::string_view key : {kEchoKey, std::string_view("demian_fake/prompt")}) {
    int i = serve::FindKey(reply, *entries, key);
    if (i < 0) continue;
    auto s = serve::DecodeStr((*entries)[i].value.In(reply));
    if (s.ok()) return std::string(*s);
  }
  return std::nullopt;
}

}  // namespace demian::rollout
