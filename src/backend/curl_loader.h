// curl_loader.h — libcurl is dlopen'ed on first use instead of being linked: it and its
// dependency closure (OpenSSL, GnuTLS, Kerberos, LDAP, SSH, RTMP, IDN, ... ~30 shared objects in
// Debian's build) cost every demian process ~11 ms of CPU in the dynamic loader, though only the
// HTTP client (http_client.h: the openai backend, the openai instruction source) speaks HTTP;
// kinematic runs, inspect, export, eval and report never do. curl_loader.cc defines the libcurl functions DeMiAn
// (and its tests and benchmarks) call, each forwarding to the loaded library's symbol; the
// variadic setopt/getinfo forward their one argument by the option's type, as libcurl reads it.
//
// The soname is libcurl.so.4 (libcurl's ABI since 7.16), loaded by common/lazy_library.h. When
// it cannot be loaded, CurlStatus() is NotFound naming it and dlerror(), and the forwarders fail
// the way libcurl fails (CURLE_FAILED_INIT, CURLM_INTERNAL_ERROR, nullptr) rather than crash; the
// HTTP client checks CurlStatus() when it is made, so the user sees the loader's message.
//
// Thread-safety: the library is loaded once (std::call_once); everything here may be called
// from any thread (libcurl's own rules for its handles apply).
#pragma once

#include "common/status.h"

namespace demian::backend {

// Loads libcurl if not yet done; Ok, or NotFound naming the library and dlerror().
Status CurlStatus();

}  // namespace demian::backend
