#include "common/lazy_library.h"

#include <dlfcn.h>

namespace demian {

void LazyLibrary::Load() const {
  std::call_once(once_, [this] {
    handle_ = dlopen(soname_, RTLD_LAZY | RTLD_LOCAL);
    if (!handle_) {
      const char* e = dlerror();
      error_ = std::string("cannot load ") + what_ + " (" + soname_ + "): " + (e ? e : "unknown error") + " (" +
               hint_ + ")";
    }
  });
}

Status LazyLibrary::status() const {
  Load();
  if (!error_.empty()) return Status::NotFound(error_);
  return Status::Ok();
}

void* LazyLibrary::Symbol(const char* name) const {
  Load();
  return handle_ ? dlsym(handle_, name) : nullptr;
}

}  // namespace demian
