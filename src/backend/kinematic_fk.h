// kinematic_fk.h — the kinematic backend's forward-kinematics view of a request: for a
// joint-space arm whose preset knows the link geometry (Embodiment::kinematics, see
// dataset/kinematics.h), the request's frames gain the end-effector position computed per frame
// (three values appended to every state row) and the embodiment describes them as its eef_pos,
// so the motion and arm-pose captions speak of the gripper's path in the base frame's words
// ("moves forward and down") instead of joint by joint.
//
// Ownership: the view owns the extended frames and embodiment; `request` points into it, so a
// view is neither copied nor moved. Thread-safety: one view per request.
#pragma once

#include "backend/backend.h"
#include "dataset/dataset.h"
#include "dataset/embodiment.h"

namespace demian::backend::kinematic {

struct FkView {
  FkView() = default;
  FkView(const FkView&) = delete;
  FkView& operator=(const FkView&) = delete;
  dataset::FrameData frames;
  dataset::Embodiment embodiment;
  AnnotationRequest request;  // the original request, with frames/embodiment pointing here
};

// Fills `view` and returns true when the request's embodiment has a chain that fits its frames
// and no end-effector of its own (nor hands); false (view untouched) otherwise.
bool ApplyForwardKinematics(const AnnotationRequest& request, FkView* view);

}  // namespace demian::backend::kinematic
