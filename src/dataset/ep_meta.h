// ep_meta.h — RoboCasa's episode metadata (`ep_meta`) as an EpisodeMeta, shared by the LeRobot
// reader (extras/episode_XXXXXX/ep_meta.json) and the robomimic/RoboCasa HDF5 reader (the demo
// attribute `ep_meta`).
//
// Lenient: collects what is there. scene = `scene` when a string, else "layout <layout_id>,
// style <style_id>"; objects = object_cfgs[].info.cat (else .cat, .obj_groups, .name);
// fixtures = fixture_refs values, then fixtures' keys (an object) or entries (strings, or
// objects' `name`), distinct, in that order. A JSON string holding JSON (double-encoded by some
// exporters) is decoded first. raw = the document as given. Never throws.
//
// Thread-safety: a pure function.
#pragma once

#include <nlohmann/json.hpp>

#include "dataset/dataset.h"

namespace demian::dataset {

EpisodeMeta ParseRoboCasaEpMeta(nlohmann::json j);

}  // namespace demian::dataset
