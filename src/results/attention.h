// attention.h — the seed's Figure 3: the action expert's attention over the prompt's tokens, read
// from `demian eval --attention-at STEP` output (OUT.attention.json, rollout/harness.h) and drawn
// as bar plots, one panel per policy/episode (e.g. the task-only baseline and an
// annotation-trained policy on the same episode seed).
//
// A panel holds one episode's attention at one control step: per prefix token its label and kind
// ("image", "state", "task" — <bos> and the task words —, "annotation"), the mean over layers and
// heads, and the per-layer, per-head values. The bars show the prompt's tokens (task and
// annotation kinds) with their mean weight; the image and state tokens' total share is printed
// beside each panel, so the bars' scale is that of the whole prefix.
//
// Thread-safety: pure functions. Errors: LoadAttention — NotFound/Io (file), Corrupt (not JSON
// or not an attention file), InvalidArgument (sizes that disagree), each naming the file.
#pragma once

#include <string>
#include <vector>

#include "common/status.h"

namespace demian::results {

struct AttentionPanel {
  std::string label;      // which policy: the file's stem ("attention-pc-baseline")
  std::string task, condition, prompt;
  int seed = 0, episode = 0, step = 0;
  bool success = false;
  std::vector<std::string> tokens, kinds;
  int layers = 0, heads = 0;
  std::vector<double> mean;      // [tokens]
  std::vector<double> per_head;  // [layers, heads, tokens]

  // Sum of `mean` over the tokens of one kind.
  double Share(const std::string& kind) const;
};

// Panels of every episode of the file that carries attention (episodes whose policy sent none
// are skipped; a file with none at all is InvalidArgument). `label` defaults to the file name
// without ".attention.json".
Result<std::vector<AttentionPanel>> LoadAttention(const std::string& path, const std::string& label = "");

// One SVG with a bar plot per panel, all on one y scale.
std::string AttentionSvg(const std::vector<AttentionPanel>& panels);
// Per panel: the episode, step, prompt, the shares of image/state/task/annotation tokens and the
// prompt tokens ranked by weight (top 8).
std::string AttentionMarkdown(const std::vector<AttentionPanel>& panels);

}  // namespace demian::results
