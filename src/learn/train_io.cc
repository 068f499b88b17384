#include "learn/train_io.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <vector>

namespace demian::learn {

namespace fs = std::filesystem;

Status WriteFileAtomic(const fs::path& path, const std::string& content) {
  fs::path tmp = path;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << content;
    out.close();
    if (!out) return Status::Io("cannot write " + tmp.string());
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return Status::Io("cannot rename " + tmp.string() + ": " + ec.message());
  return Status::Ok();
}

Result<nlohmann::json> ReadJson(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path.string() + ": missing");
  std::stringstream ss;
  ss << in.rdbuf();
  auto j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded()) return Status::Corrupt(path.string() + ": not JSON");
  return j;
}

nlohmann::json CheckpointIdentity(const nlohmann::json& meta) {
  nlohmann::json id = meta;
  if (id.contains("train") && id["train"].is_object())
    for (const char* k : {"steps", "threads", "log_every", "checkpoint_every"}) id["train"].erase(k);
  return id;
}

Status PrepareCheckpointDir(const fs::path& out, const nlohmann::json& meta) {
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) return Status::Io("cannot create " + out.string() + ": " + ec.message());
  if (fs::exists(out / "config.json", ec)) {
    DEMIAN_ASSIGN_OR_RETURN(auto old, ReadJson(out / "config.json"));
    if (CheckpointIdentity(old) != CheckpointIdentity(meta))
      return Status::InvalidArgument(out.string() +
                                     " holds a checkpoint trained with other data or configuration; "
                                     "use a new --out (or delete it)");
  }
  return WriteFileAtomic(out / "config.json", meta.dump(2) + "\n");
}

std::string StepName(int64_t step) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "step-%08lld", static_cast<long long>(step));
  return buf;
}

Status SaveCheckpoint(const fs::path& out, int64_t step, const std::shared_ptr<torch::nn::Module>& model,
                      torch::optim::Optimizer& optimizer, const nlohmann::json& state) {
  const std::string name = StepName(step);
  const fs::path tmp = out / (".tmp-" + name), dir = out / name;
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) return Status::Io("cannot create " + tmp.string() + ": " + ec.message());
  torch::save(model, (tmp / "model.pt").string());
  torch::save(optimizer, (tmp / "optimizer.pt").string());
  DEMIAN_RETURN_IF_ERROR(WriteFileAtomic(tmp / "state.json", state.dump(2) + "\n"));
  fs::remove_all(dir, ec);
  fs::rename(tmp, dir, ec);
  if (ec) return Status::Io("cannot rename " + tmp.string() + " to " + dir.string() + ": " + ec.message());
  DEMIAN_RETURN_IF_ERROR(WriteFileAtomic(out / "latest", name + "\n"));
  // Keep the two newest step directories.
  std::vector<fs::path> steps;
  for (const auto& e : fs::directory_iterator(out, ec))
    if (e.is_directory() && e.path().filename().string().rfind("step-", 0) == 0) steps.push_back(e.path());
  std::sort(steps.begin(), steps.end());
  for (size_t i = 0; i + 2 < steps.size(); ++i) fs::remove_all(steps[i], ec);
  return Status::Ok();
}

double WarmupCosine(double lr, int64_t warmup, int64_t steps, int64_t step) {
  if (warmup > 0 && step < warmup) return lr * static_cast<double>(step + 1) / static_cast<double>(warmup);
  const double span = static_cast<double>(std::max<int64_t>(1, steps - warmup));
  const double p = std::min(1.0, static_cast<double>(step - warmup) / span);
  return lr * (0.1 + 0.9 * 0.5 * (1.0 + std::cos(M_PI * p)));
}

}  // namespace demian::learn
