#include "rollout/record.h"

#include <filesystem>
#include <fstream>

#include <fmt/format.h>

namespace demian::rollout {

namespace fs = std::filesystem;

namespace {

Status WriteText(const fs::path& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return Status::Io(path.string() + ": cannot create file");
  f << text;
  f.close();
  if (!f) return Status::Io(path.string() + ": write failed");
  return Status::Ok();
}

std::string Html(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace

Result<EpisodeRecorder> EpisodeRecorder::Open(const std::string& dir, const std::string& id, int width, int height,
                                              int fps) {
  DEMIAN_ASSIGN_OR_RETURN(auto w, video::Mp4Writer::Open((fs::path(dir) / (id + ".mp4")).string(), width, height, fps));
  return EpisodeRecorder(dir, id, std::move(w));
}

Status EpisodeRecorder::Frame(const Image& front, int step) {
  (void)step;
  return writer_->Write(front);
}

void EpisodeRecorder::Prompt(int step, const std::string& prompt) { prompts_.emplace_back(step, prompt); }

Status EpisodeRecorder::Close(bool success, int phases_reached, int steps) {
  DEMIAN_RETURN_IF_ERROR(writer_->Close());
  nlohmann::ordered_json j;
  j["id"] = id_;
  j["success"] = success;
  j["phases_reached"] = phases_reached;
  j["steps"] = steps;
  j["prompts"] = nlohmann::ordered_json::array();
  for (const auto& [s, p] : prompts_) j["prompts"].push_back({{"step", s}, {"prompt", p}});
  return WriteText(fs::path(dir_) / (id_ + ".json"), j.dump(2) + "\n");
}

Status WriteRecordIndex(const std::string& dir, const std::vector<nlohmann::ordered_json>& episodes) {
  std::vector<const nlohmann::ordered_json*> order;
  for (const auto& e : episodes)
    if (!e.value("success", false)) order.push_back(&e);
  for (const auto& e : episodes)
    if (e.value("success", false)) order.push_back(&e);
  int successes = 0;
  for (const auto& e : episodes) successes += e.value("success", false) ? 1 : 0;
  std::string rows;
  for (const auto* e : order) {
    const bool ok = e->value("success", false);
    std::string prompts;
    if (e->contains("prompts"))
      for (const auto& p : (*e)["prompts"])
        prompts += fmt::format("<div><b>step {}</b> {}</div>", p.value("step", 0), Html(p.value("prompt", "")));
    std::string video = e->value("video", "");
    std::string error = (*e)["error"].is_string() ? (*e)["error"].get<std::string>() : "";
    rows += fmt::format(
        "<tr class=\"{}\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"outcome\">{}</td><td>{}/{}</td>"
        "<td>{}</td><td>{}</td><td>{}</td></tr>\n",
        ok ? "ok" : "fail", Html(e->value("task", "")), Html(e->value("condition", "")), e->value("seed", 0),
        e->value("episode", 0), ok ? "success" : (error.empty() ? "failure" : "error: " + Html(error)),
        e->value("phases_reached", 0), e->value("phases", 0), e->value("steps", 0), prompts,
        video.empty() ? "" : fmt::format("<video src=\"{}\" controls muted loop preload=\"none\" width=\"256\"></video>", Html(video)));
  }
  const std::string page = fmt::format(R"HTML(<!doctype html>
<html><head><meta charset="utf-8"><title>demian eval: {} episodes</title>
<style>
body {{ font: 14px sans-serif; margin: 1em; }}
table {{ border-collapse: collapse; }}
td, th {{ border: 1px solid #ccc; padding: 4px 6px; vertical-align: top; }}
tr.fail .outcome {{ color: #b00; font-weight: bold; }}
tr.ok .outcome {{ color: #070; }}
body.only-fail tr.ok {{ display: none; }}
</style></head>
<body>
<h1>demian eval</h1>
<p>{} episodes, {} successes ({:.1f}%). Failures first. Prompts: what the policy saw from that control step on.</p>
<label><input type="checkbox" onchange="document.body.classList.toggle('only-fail', this.checked)"> failures only</label>
<table>
<tr><th>task</th><th>condition</th><th>seed</th><th>episode</th><th>outcome</th><th>phases</th><th>steps</th><th>prompts</th><th>front camera</th></tr>
{}</table>
</body></html>
)HTML",
                                       episodes.size(), episodes.size(), successes,
                                       episodes.empty() ? 0.0 : 100.0 * successes / episodes.size(), rows);
  return WriteText(fs::path(dir) / "index.html", page);
}

}  // namespace demian::rollout
