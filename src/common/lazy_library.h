// lazy_library.h — a shared library dlopen'ed once, on first use, instead of being linked, so a
// process that never needs it never pays the dynamic loader for it and its dependency closure
// (video/ffmpeg_loader.cc, dataset/hdf5_loader.cc, backend/curl_loader.cc define the library's
// functions as forwarders to the symbols found here). Loaded RTLD_LAZY | RTLD_LOCAL: nothing is
// added to the global scope, so no other library binds to its symbols by accident.
//
// Ownership: the strings given to the constructor must outlive the object (they are literals);
// the handle is never closed (forwarders keep its symbols for the life of the process).
// Thread-safety: status() and Symbol() may be called from any thread; the load runs once.
#pragma once

#include <mutex>
#include <string>

#include "common/status.h"

namespace demian {

class LazyLibrary {
 public:
  // `what` names the library for people ("libcurl", "FFmpeg"); `install_hint` says how to get
  // it, e.g. "Debian: apt-get install libcurl4".
  LazyLibrary(const char* soname, const char* what, const char* install_hint)
      : soname_(soname), what_(what), hint_(install_hint) {}
  LazyLibrary(const LazyLibrary&) = delete;
  LazyLibrary& operator=(const LazyLibrary&) = delete;

  // Loads the library if not yet done: Ok, or NotFound naming it with dlerror() and the hint.
  Status status() const;
  // The address of `name` in the loaded library; nullptr when it is not loaded or lacks it.
  void* Symbol(const char* name) const;

 private:
  void Load() const;

  const char* soname_;
  const char* what_;
  const char* hint_;
  mutable std::once_flag once_;
  mutable void* handle_ = nullptr;
  mutable std::string error_;  // empty when loaded
};

}  // namespace demian
