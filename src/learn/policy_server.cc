#include "learn/policy_server.h"

#include <string_view>
#include <vector>

#include "serve/openpi_codec.h"
#include "serve/openpi_server.h"

namespace demian::learn {

using serve::Packer;
using serve::PackStr;

namespace {

std::string Metadata(const Policy& policy) {
  const auto& m = policy.meta();
  msgpack::sbuffer buf;
  Packer pk(buf);
  pk.pack_map(8);
  PackStr(pk, "policy");
  PackStr(pk, "demian-vla");
  PackStr(pk, "step");
  pk.pack_int64(policy.step());
  PackStr(pk, "action_horizon");
  pk.pack_int(m.model.horizon);
  PackStr(pk, "action_dim");
  pk.pack_int(m.model.action_dim);
  PackStr(pk, "state_dim");
  pk.pack_int(m.model.state_dim);
  PackStr(pk, "image_size");
  pk.pack_int(m.model.image_size);
  PackStr(pk, "image_keys");
  pk.pack_array(static_cast<uint32_t>(m.observation_keys.size()));
  for (const auto& k : m.observation_keys) PackStr(pk, k);
  PackStr(pk, "state_key");
  PackStr(pk, m.state_key);
  return std::string(buf.data(), buf.size());
}

struct Parsed {
  Observation observation;
  bool attention = false;
};

Result<Parsed> ParseObservation(std::string_view frame, const CheckpointMeta& meta) {
  DEMIAN_ASSIGN_OR_RETURN(auto entries, serve::ScanMap(frame));
  Parsed p;
  for (const auto& key : meta.observation_keys) {
    int i = serve::FindKey(frame, entries, key);
    if (i < 0) return Status::InvalidArgument("observation has no '" + key + "' image");
    auto arr = serve::DecodeNdArray(entries[static_cast<size_t>(i)].value.In(frame));
    if (!arr.ok()) return arr.status().WithContext(key);
    auto img = serve::ImageFromNdArray(*arr);
    if (!img.ok()) return img.status().WithContext(key);
    p.observation.images.push_back(std::move(*img));
  }
  int s = serve::FindKey(frame, entries, meta.state_key);
  if (s < 0) return Status::InvalidArgument("observation has no '" + meta.state_key + "'");
  auto st = serve::DecodeNdArray(entries[static_cast<size_t>(s)].value.In(frame));
  if (!st.ok()) return st.status().WithContext(meta.state_key);
  if (st->dtype.size() < 2 || (st->dtype[1] != 'f' && st->dtype[1] != 'i' && st->dtype[1] != 'u'))
    return Status::InvalidArgument(meta.state_key + ": dtype " + st->dtype + " is not numeric");
  for (int64_t k = 0; k < st->elements(); ++k)
    p.observation.state.push_back(static_cast<float>(serve::NdArrayElement(*st, k)));
  int pr = serve::FindKey(frame, entries, "prompt");
  if (pr >= 0) {
    auto text = serve::DecodeStr(entries[static_cast<size_t>(pr)].value.In(frame));
    if (!text.ok()) return Status::InvalidArgument("'prompt' is not a string");
    p.observation.prompt = std::string(*text);
  }
  int at = serve::FindKey(frame, entries, "demian/attention");
  if (at >= 0) {
    auto flag = serve::DecodeScalar(entries[static_cast<size_t>(at)].value.In(frame));
    if (!flag.ok()) return Status::InvalidArgument("'demian/attention' is not a bool");
    p.attention = *flag != 0;
  }
  return p;
}

void PackFloats(Packer& pk, const std::vector<float>& v, const std::vector<int64_t>& shape) {
  serve::PackNdArray(pk, "<f4", shape,
                     std::string_view(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float)));
}

std::string Reply(const PolicyOutput& out, const std::string& prompt) {
  msgpack::sbuffer buf;
  Packer pk(buf);
  pk.pack_map(out.has_attention ? 5 : 4);
  PackStr(pk, "actions");
  PackFloats(pk, out.actions, {out.horizon, out.action_dim});
  PackStr(pk, "demian/prompt");
  PackStr(pk, prompt);
  for (const char* timing : {"policy_timing", "server_timing"}) {
    PackStr(pk, timing);
    pk.pack_map(1);
    PackStr(pk, "infer_ms");
    pk.pack_double(out.infer_ms);
  }
  if (out.has_attention) {
    const auto& a = out.attention;
    PackStr(pk, "demian/attention");
    pk.pack_map(6);
    PackStr(pk, "tokens");
    pk.pack_array(static_cast<uint32_t>(a.tokens.size()));
    for (const auto& t : a.tokens) PackStr(pk, t);
    PackStr(pk, "kinds");
    pk.pack_array(static_cast<uint32_t>(a.kinds.size()));
    for (const auto& t : a.kinds) PackStr(pk, t);
    PackStr(pk, "layers");
    pk.pack_int(a.layers);
    PackStr(pk, "heads");
    pk.pack_int(a.heads);
    PackStr(pk, "mean");
    PackFloats(pk, a.mean, {static_cast<int64_t>(a.mean.size())});
    PackStr(pk, "per_head");
    PackFloats(pk, a.per_head, {a.layers, a.heads, static_cast<int64_t>(a.mean.size())});
  }
  return std::string(buf.data(), buf.size());
}

// One connection's session: observations in, actions out (inference is serialised by Policy).
class VlaSession : public serve::OpenpiSession {
 public:
  explicit VlaSession(Policy& policy) : policy_(policy) {}
  Result<std::string> Answer(std::string_view request) override {
    DEMIAN_ASSIGN_OR_RETURN(auto parsed, ParseObservation(request, policy_.meta()));
    // A model with history sees the previous request's state and reply: one connection is one
    // episode (demian eval and demian serve open one per episode).
    parsed.observation.previous_state = previous_state_;
    parsed.observation.previous_actions = previous_actions_;
    DEMIAN_ASSIGN_OR_RETURN(auto out, policy_.Infer(parsed.observation, parsed.attention));
    previous_state_ = parsed.observation.state;
    previous_actions_ = out.actions;
    return Reply(out, parsed.observation.prompt);
  }

 private:
  Policy& policy_;
  std::vector<float> previous_state_;    // empty before the first answered request
  std::vector<float> previous_actions_;  // the last reply's chunk
};

}  // namespace

struct PolicyServer::Impl {
  std::unique_ptr<serve::OpenpiServer> server;
};

PolicyServer::PolicyServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PolicyServer::~PolicyServer() { Stop(); }
uint16_t PolicyServer::port() const { return impl_->server->port(); }
int64_t PolicyServer::requests() const { return impl_->server->answered(); }

Result<std::unique_ptr<PolicyServer>> PolicyServer::Start(Policy& policy, const PolicyServerOptions& options) {
  serve::OpenpiServerOptions o;
  o.host = options.host;
  o.port = options.port;
  o.name = "demian policy";
  o.metadata = Metadata(policy);
  o.max_frame_bytes = options.max_frame_bytes;
  auto impl = std::make_unique<Impl>();
  DEMIAN_ASSIGN_OR_RETURN(impl->server,
                          serve::OpenpiServer::Start(o, [&policy](int64_t) { return std::make_unique<VlaSession>(policy); }));
  return std::unique_ptr<PolicyServer>(new PolicyServer(std::move(impl)));
}

void PolicyServer::Stop() {
  if (impl_ && impl_->server) impl_->server->Stop();
}

}  // namespace demian::learn
