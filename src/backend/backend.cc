// backend.cc — the small shared parts of backend.h.
#include "backend/backend.h"

namespace demian::backend {

const char* StatusName(AnnotationStatus s) {
  switch (s) {
    case AnnotationStatus::kOk: return "ok";
    case AnnotationStatus::kFailed: return "failed";
    case AnnotationStatus::kAbstained: return "abstained";
    case AnnotationStatus::kUnavailable: return "unavailable";
  }
  return "failed";
}

}  // namespace demian::backend
