// render.h — headless MuJoCo rendering through OSMesa (software OpenGL, no display needed).
//
// A Renderer owns an OSMesa context, its colour buffer and MuJoCo's mjvScene/mjrContext for one
// model; Render() draws the model's named camera offscreen and returns an RGB image with the
// top row first (OpenGL reads bottom-up; the rows are flipped).
//
// Ownership: borrows the mjModel, which must outlive the Renderer. Movable, not copyable.
// Thread-safety: a Renderer belongs to the thread that created it: Render() on another thread is
// an Internal error, and it is destroyed on that thread too. Several Renderers may live on one
// thread (Render() makes its own context current first) and on several threads at once: every
// call into OSMesa/MuJoCo's GL renderer, of any Renderer, takes one process-wide lock, so Mesa
// never runs for two contexts at the same time (two OSMesa contexts of a process share
// llvmpipe's screen; see docs/eval.md, "Rendering from several threads").
//
// Errors: kUnavailable when OSMesa cannot create a context (e.g. the library lacks the
// requested format); kInvalidArgument for an unknown camera or a size above the model's
// offscreen buffer (<visual><global offwidth/offheight>).
#pragma once

#include <memory>
#include <string>

#include <mujoco/mujoco.h>

#include "common/image.h"
#include "common/status.h"

namespace demian::sample {

class Renderer {
 public:
  static Result<Renderer> Create(const mjModel* model, int width, int height);

  ~Renderer();
  Renderer(Renderer&& other) noexcept;
  Renderer& operator=(Renderer&& other) noexcept;
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders `data` (kinematics already computed, e.g. by mj_forward) from camera `camera`.
  Result<Image> Render(mjData* data, const std::string& camera);

 private:
  struct State;
  explicit Renderer(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace demian::sample
