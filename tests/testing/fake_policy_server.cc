#include "testing/fake_policy_server.h"

#include <chrono>
#include <cstdio>
#include <mutex>
#include <string_view>

#include <nlohmann/json.hpp>

#include "serve/openpi_codec.h"
#include "serve/openpi_server.h"

namespace demian::serve {

namespace {

void PackJson(Packer& pk, const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::object:
      pk.pack_map(static_cast<uint32_t>(j.size()));
      for (auto it = j.begin(); it != j.end(); ++it) {
        PackStr(pk, it.key());
        PackJson(pk, it.value());
      }
      break;
    case nlohmann::json::value_t::array:
      pk.pack_array(static_cast<uint32_t>(j.size()));
      for (const auto& v : j) PackJson(pk, v);
      break;
    case nlohmann::json::value_t::string: PackStr(pk, j.get<std::string>()); break;
    case nlohmann::json::value_t::boolean: pk.pack(j.get<bool>()); break;
    case nlohmann::json::value_t::number_integer: pk.pack_int64(j.get<int64_t>()); break;
    case nlohmann::json::value_t::number_unsigned: pk.pack_uint64(j.get<uint64_t>()); break;
    case nlohmann::json::value_t::number_float: pk.pack_double(j.get<double>()); break;
    default: pk.pack_nil(); break;
  }
}

}  // namespace

struct FakePolicyServer::Impl {
  FakePolicyOptions options;
  std::unique_ptr<OpenpiServer> server;

  mutable std::mutex mu;
  std::vector<ReceivedRequest> requests;
  std::string last_request, last_reply;
  std::FILE* log = nullptr;

  ~Impl() {
    if (log) std::fclose(log);
  }

  void Record(const ReceivedRequest& r, std::string_view frame) {
    std::lock_guard lock(mu);
    requests.push_back(r);
    last_request = std::string(frame);
    if (log) {
      nlohmann::json j = {{"connection", r.connection}, {"request", r.index}, {"prompt", r.prompt},
                          {"bytes", r.bytes}};
      std::string line = j.dump() + "\n";
      std::fwrite(line.data(), 1, line.size(), log);
      std::fflush(log);
    }
  }

  std::string Reply(int64_t index, const std::string& prompt) const {
    msgpack::sbuffer buf;
    Packer pk(buf);
    bool done = !options.done_key.empty();
    pk.pack_map(2 + (options.echo_prompt ? 1 : 0) + (done ? 1 : 0));
    std::vector<float> actions(static_cast<size_t>(options.horizon) * options.action_dim);
    for (size_t i = 0; i < actions.size(); ++i) actions[i] = static_cast<float>(index) + 0.001f * i;
    PackStr(pk, "actions");
    PackNdArray(pk, "<f4", {options.horizon, options.action_dim},
                std::string_view(reinterpret_cast<const char*>(actions.data()), actions.size() * 4));
    PackStr(pk, "server_timing");
    pk.pack_map(1);
    PackStr(pk, "infer_ms");
    pk.pack_double(options.latency.count() / 1000.0);
    if (options.echo_prompt) {
      PackStr(pk, "demian_fake/prompt");
      PackStr(pk, prompt);
    }
    if (done) {
      PackStr(pk, options.done_key);
      bool fire = options.done_every > 0 && (index + 1) % options.done_every == 0;
      PackNpFloat64(pk, fire ? 1.0 : 0.0);
    }
    return std::string(buf.data(), buf.size());
  }
};

namespace {

// One connection: records each request and answers it with the canned reply.
class FakeSession : public OpenpiSession {
 public:
  FakeSession(FakePolicyServer::Impl& impl, int64_t connection) : impl_(impl), connection_(connection) {}

  Result<std::string> Answer(std::string_view frame) override {
    auto received = std::chrono::steady_clock::now();
    DEMIAN_ASSIGN_OR_RETURN(auto parsed, ParseRequest(frame, ""));
    ReceivedRequest r;
    r.connection = connection_;
    r.index = index_;
    r.has_prompt = parsed.prompt_index >= 0;
    r.prompt = std::string(parsed.prompt);
    r.bytes = frame.size();
    r.received = received;
    for (const auto& e : parsed.entries) r.keys.emplace_back(e.key_text.value_or(""));
    impl_.Record(r, frame);
    std::string reply = impl_.Reply(index_++, r.prompt);
    std::lock_guard lock(impl_.mu);
    impl_.last_reply = reply;
    return reply;
  }

 private:
  FakePolicyServer::Impl& impl_;
  int64_t connection_;
  int64_t index_ = 0;
};

}  // namespace

FakePolicyServer::FakePolicyServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
FakePolicyServer::~FakePolicyServer() { Stop(); }

Result<std::unique_ptr<FakePolicyServer>> FakePolicyServer::Start(const FakePolicyOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  nlohmann::json meta = nlohmann::json::parse(options.metadata_json, nullptr, false);
  if (meta.is_discarded() || !meta.is_object()) return Status::InvalidArgument("fake policy metadata must be a JSON object");
  msgpack::sbuffer mb;
  Packer pk(mb);
  PackJson(pk, meta);
  if (options.horizon <= 0 || options.action_dim <= 0) return Status::InvalidArgument("horizon and action dim must be positive");
  if (!options.prompts_log.empty()) {
    impl->log = std::fopen(options.prompts_log.c_str(), "a");
    if (!impl->log) return Status::Io("cannot open " + options.prompts_log + " for appending");
  }
  OpenpiServerOptions so;
  so.host = options.host;
  so.port = options.port;
  so.name = "fake policy server";
  so.metadata.assign(mb.data(), mb.size());
  so.latency = options.latency;
  so.max_frame_bytes = options.max_frame_bytes;
  Impl* p = impl.get();
  DEMIAN_ASSIGN_OR_RETURN(impl->server, OpenpiServer::Start(so, [p](int64_t connection) {
                            return std::make_unique<FakeSession>(*p, connection);
                          }));
  return std::unique_ptr<FakePolicyServer>(new FakePolicyServer(std::move(impl)));
}

uint16_t FakePolicyServer::port() const { return impl_->server->port(); }
std::string FakePolicyServer::url() const { return impl_->server->url(); }

std::vector<ReceivedRequest> FakePolicyServer::Requests() const {
  std::lock_guard lock(impl_->mu);
  return impl_->requests;
}
std::string FakePolicyServer::LastRawRequest() const {
  std::lock_guard lock(impl_->mu);
  return impl_->last_request;
}
std::string FakePolicyServer::LastRawReply() const {
  std::lock_guard lock(impl_->mu);
  return impl_->last_reply;
}
int64_t FakePolicyServer::connections() const { return impl_->server->connections(); }

void FakePolicyServer::DropConnections() { impl_->server->DropConnections(); }
bool FakePolicyServer::DropConnection(int64_t connection) { return impl_->server->DropConnection(connection); }

void FakePolicyServer::Stop() {
  if (!impl_ || !impl_->server) return;
  impl_->server->Stop();  // joins the sessions before the log closes
  std::lock_guard lock(impl_->mu);
  if (impl_->log) std::fclose(impl_->log);
  impl_->log = nullptr;
}

}  // namespace demian::serve
