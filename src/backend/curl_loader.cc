// libcurl loaded on first use (curl_loader.h). Each definition has the signature curl.h
// declares (a mismatch is a compile error: the header is included above) and forwards to the
// symbol of the loaded library. The names are parenthesised so that curl's type-checking macros
// (typecheck-gcc.h, active wherever curl.h is included first in a unity build) do not expand them.
#include "backend/curl_loader.h"

#include <curl/curl.h>

#include <cstdarg>

#include "common/lazy_library.h"

namespace demian::backend {
namespace {

// libcurl's ABI soname since 7.16.
const LazyLibrary& Curl() {
  static const LazyLibrary lib("libcurl.so.4", "libcurl", "Debian: apt-get install libcurl4");
  return lib;
}

void* Symbol(const char* name) { return Curl().Symbol(name); }

template <typename Fn>
Fn Resolve(const char* name) {
  return reinterpret_cast<Fn>(Symbol(name));
}

// The option's argument type, from the ranges curl.h numbers options in (CURLOPTTYPE_*); the
// same for CURLoption and CURLMoption.
enum class ArgKind { kLong, kPointer, kFunction, kOffT };
ArgKind KindOf(int option) {
  if (option < CURLOPTTYPE_OBJECTPOINT) return ArgKind::kLong;
  if (option < CURLOPTTYPE_FUNCTIONPOINT) return ArgKind::kPointer;  // object, string, slist, cb pointers
  if (option < CURLOPTTYPE_OFF_T) return ArgKind::kFunction;
  if (option < CURLOPTTYPE_BLOB) return ArgKind::kOffT;
  return ArgKind::kPointer;  // struct curl_blob*
}

// Calls `fn(handle, option, <the one variadic argument>)` with the argument read as its type.
template <typename R, typename H, typename O>
R ForwardOption(R (*fn)(H, O, ...), H handle, O option, va_list ap) {
  switch (KindOf(static_cast<int>(option))) {
    case ArgKind::kLong:
      return fn(handle, option, va_arg(ap, long));
    case ArgKind::kFunction:
      return fn(handle, option, va_arg(ap, void (*)(void)));
    case ArgKind::kOffT:
      return fn(handle, option, va_arg(ap, curl_off_t));
    case ArgKind::kPointer:
      break;
  }
  return fn(handle, option, va_arg(ap, void*));
}

}  // namespace

Status CurlStatus() { return Curl().status(); }

}  // namespace demian::backend

using ::demian::backend::ForwardOption;
using ::demian::backend::Resolve;

#define DEMIAN_CURL(ret, name, params, args, fail)               \
  ret(name) params {                                             \
    using Fn = ret(*) params;                                    \
    static const Fn fn = Resolve<Fn>(#name);                     \
    if (!fn) return fail;                                        \
    return fn args;                                              \
  }

extern "C" {

DEMIAN_CURL(CURLcode, curl_global_init, (long flags), (flags), CURLE_FAILED_INIT)
DEMIAN_CURL(CURL*, curl_easy_init, (void), (), nullptr)
DEMIAN_CURL(CURLcode, curl_easy_perform, (CURL * curl), (curl), CURLE_FAILED_INIT)
DEMIAN_CURL(const char*, curl_easy_strerror, (CURLcode code), (code), "libcurl is not loaded")
DEMIAN_CURL(struct curl_slist*, curl_slist_append, (struct curl_slist * list, const char* data), (list, data), nullptr)
DEMIAN_CURL(CURLM*, curl_multi_init, (void), (), nullptr)
DEMIAN_CURL(CURLMcode, curl_multi_add_handle, (CURLM * multi, CURL* easy), (multi, easy), CURLM_INTERNAL_ERROR)
DEMIAN_CURL(CURLMcode, curl_multi_remove_handle, (CURLM * multi, CURL* easy), (multi, easy), CURLM_INTERNAL_ERROR)
DEMIAN_CURL(CURLMcode, curl_multi_perform, (CURLM * multi, int* running), (multi, running), CURLM_INTERNAL_ERROR)
DEMIAN_CURL(CURLMcode, curl_multi_cleanup, (CURLM * multi), (multi), CURLM_INTERNAL_ERROR)
DEMIAN_CURL(CURLMsg*, curl_multi_info_read, (CURLM * multi, int* msgs_in_queue), (multi, msgs_in_queue), nullptr)
DEMIAN_CURL(CURLMcode, curl_multi_poll,
            (CURLM * multi, struct curl_waitfd extra_fds[], unsigned int extra_nfds, int timeout_ms, int* ret),
            (multi, extra_fds, extra_nfds, timeout_ms, ret), CURLM_INTERNAL_ERROR)
DEMIAN_CURL(CURLMcode, curl_multi_wakeup, (CURLM * multi), (multi), CURLM_INTERNAL_ERROR)

void(curl_easy_cleanup)(CURL* curl) {
  using Fn = void (*)(CURL*);
  static const Fn fn = Resolve<Fn>("curl_easy_cleanup");
  if (fn) fn(curl);
}

void(curl_slist_free_all)(struct curl_slist* list) {
  using Fn = void (*)(struct curl_slist*);
  static const Fn fn = Resolve<Fn>("curl_slist_free_all");
  if (fn) fn(list);
}

CURLcode(curl_easy_setopt)(CURL* curl, CURLoption option, ...) {
  using Fn = CURLcode (*)(CURL*, CURLoption, ...);
  static const Fn fn = Resolve<Fn>("curl_easy_setopt");
  if (!fn) return CURLE_FAILED_INIT;
  va_list ap;
  va_start(ap, option);
  const CURLcode rc = ForwardOption(fn, curl, option, ap);
  va_end(ap);
  return rc;
}

CURLMcode(curl_multi_setopt)(CURLM* multi, CURLMoption option, ...) {
  using Fn = CURLMcode (*)(CURLM*, CURLMoption, ...);
  static const Fn fn = Resolve<Fn>("curl_multi_setopt");
  if (!fn) return CURLM_INTERNAL_ERROR;
  va_list ap;
  va_start(ap, option);
  const CURLMcode rc = ForwardOption(fn, multi, option, ap);
  va_end(ap);
  return rc;
}

// Every CURLINFO_* takes one pointer (to a long, double, char*, curl_off_t, slist*, socket...).
CURLcode(curl_easy_getinfo)(CURL* curl, CURLINFO info, ...) {
  using Fn = CURLcode (*)(CURL*, CURLINFO, ...);
  static const Fn fn = Resolve<Fn>("curl_easy_getinfo");
  if (!fn) return CURLE_FAILED_INIT;
  va_list ap;
  va_start(ap, info);
  void* out = va_arg(ap, void*);
  va_end(ap);
  return fn(curl, info, out);
}

}  // extern "C"
