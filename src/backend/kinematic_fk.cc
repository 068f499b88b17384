#include "backend/kinematic_fk.h"

#include <algorithm>
#include <cmath>

namespace demian::backend::kinematic {

bool ApplyForwardKinematics(const AnnotationRequest& request, FkView* view) {
  if (!request.frames || !request.embodiment) return false;
  const dataset::Embodiment& e = *request.embodiment;
  if (!e.kinematics || e.eef_pos || !e.hands.empty()) return false;
  const dataset::FrameData& f = *request.frames;
  const auto& chain = *e.kinematics;
  const int need = *std::max_element(chain.indices.begin(), chain.indices.end()) + 1;
  if (f.state_dim < need || f.frames <= 0 || f.state.size() != static_cast<size_t>(f.frames) * f.state_dim)
    return false;

  const int dim = f.state_dim + 3;
  view->frames = dataset::FrameData{};
  view->frames.frames = f.frames;
  view->frames.timestamp = f.timestamp;
  view->frames.action_dim = f.action_dim;
  view->frames.action = f.action;
  view->frames.task_index = f.task_index;
  view->frames.state_dim = dim;
  view->frames.state.resize(static_cast<size_t>(f.frames) * dim);
  for (int64_t r = 0; r < f.frames; ++r) {
    const double* row = f.state.data() + static_cast<size_t>(r) * f.state_dim;
    double* out = view->frames.state.data() + static_cast<size_t>(r) * dim;
    std::copy(row, row + f.state_dim, out);
    auto p = dataset::ForwardPosition(chain, row);
    out[f.state_dim] = p[0];
    out[f.state_dim + 1] = p[1];
    out[f.state_dim + 2] = p[2];
  }
  view->embodiment = e;
  view->embodiment.eef_pos = dataset::VectorRef{"state", {f.state_dim, f.state_dim + 1, f.state_dim + 2}};
  view->embodiment.eef_quat.reset();
  view->embodiment.min_displacement = chain.min_displacement;  // metres now, not joint units
  view->request = request;
  view->request.frames = &view->frames;
  view->request.embodiment = &view->embodiment;
  return true;
}

}  // namespace demian::backend::kinematic
