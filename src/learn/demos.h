// demos.h — a LeRobot dataset (as `demian mix` or `demian sample` writes it) held in memory for
// training: every frame's downscaled camera images, state, action and prompt.
//
// Frames are decoded once with the project's decoder (video/frames.h, one forward pass per
// episode and camera) at the video's native size and shrunk to image_size x image_size with
// DownscaleImage, the same function the policy applies to the images a client sends, so
// training and serving see identically prepared pixels. The prompt of a frame is the text behind
// its task_index (meta/tasks.parquet); it is split into task and annotation by the episode's
// task (ep_meta "lang" when the dataset has episode metadata; else the shortest of the
// episode's prompts that every other one starts with; else the whole prompt).
//
// Memory: frames * cameras * image_size^2 * 3 bytes (300 episodes of 150 frames, two cameras at
// 64x64: 1.1 GB; at 48x48: 0.6 GB). `max_episodes` and `image_size` bound it.
//
// Ownership: a Demos owns its arrays. Thread-safety: LoadDemos is reentrant; a Demos is a value.
// Errors: those of dataset::Dataset::Open / ReadFrames and video::SampleFrames (naming the file);
// InvalidArgument when the dataset has no camera, no state, no action, or image_size is out of
// [8, 512]; Corrupt when a frame's task_index has no task row.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "common/image.h"
#include "common/status.h"
#include "learn/vocab.h"

namespace demian::learn {

struct DemoOptions {
  int image_size = 64;
  int max_episodes = 0;  // 0 = all
  int threads = 1;       // decoding threads (episodes are decoded in parallel)
};

struct Demos {
  int image_size = 0;
  int state_dim = 0;
  int action_dim = 0;
  double fps = 0;
  std::vector<std::string> cameras;        // dataset feature keys, in dataset order
  std::vector<std::string> state_names, action_names;  // per dimension, when info.json names them
  std::vector<std::string> prompts;        // by prompt id (distinct prompt texts)
  std::vector<PromptParts> prompt_parts;   // by prompt id
  std::vector<std::string> tasks;          // distinct task texts (the parts' task)

  int64_t frames = 0;                      // total frames over the episodes loaded
  std::vector<uint8_t> images;             // frames x cameras x image_size x image_size x 3
  std::vector<float> state;                // frames x state_dim
  std::vector<float> action;               // frames x action_dim
  std::vector<int32_t> prompt;             // frames: prompt id
  std::vector<int64_t> episode_of;         // frames: index into episode_start
  std::vector<int64_t> episode_start;      // per loaded episode: first frame in the arrays
  std::vector<int64_t> episode_length;

  const uint8_t* Pixels(int64_t frame, int camera) const {
    return images.data() + (static_cast<size_t>(frame) * cameras.size() + camera) * image_size * image_size * 3;
  }
};

Result<Demos> LoadDemos(const std::string& root, const DemoOptions& options);

// Area-average downscale (or nearest-neighbour upscale) of an RGB image to size x size,
// ignoring aspect ratio. Deterministic integer arithmetic.
Image DownscaleImage(const demian::Image& image, int size);

// The openpi observation key for a dataset camera: a key naming "wrist" becomes
// "observation/wrist_image", the first other camera "observation/image", further ones
// "observation/image_2", "observation/image_3", ...
std::vector<std::string> CameraObservationKeys(const std::vector<std::string>& cameras);

}  // namespace demian::learn
