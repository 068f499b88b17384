// hdf5_loader.h — libhdf5 is dlopen'ed on first use instead of being linked: Debian's
// libhdf5_serial brings libcurl (for its S3 driver) and with it TLS, Kerberos, LDAP, SSH and
// RTMP, ~35 shared objects that cost every demian process ~15 ms of CPU in the dynamic loader,
// though only HDF5 datasets (robomimic/RoboCasa, MolmoBot) and the MolmoBot sample writer use
// it. hdf5_loader.cc defines the HDF5 functions DeMiAn calls, each forwarding to the loaded
// library's symbol, and the global type and property-list ids that hdf5.h's macros read
// (H5T_NATIVE_DOUBLE is `(H5open(), H5T_NATIVE_DOUBLE_g)`): the forwarded H5open copies them
// from the library once it has initialised them.
//
// The soname is the one of the libhdf5 built against (DEMIAN_HDF5_SONAME, read from the library's
// SONAME when CMake configures: libhdf5_serial.so.103 on Debian 12), loaded by common/
// lazy_library.h. When it cannot be loaded, Hdf5Status() is NotFound naming it and dlerror(); the
// forwarders then fail the way HDF5 fails (a negative id or status), and every reader and the
// writer check it first (RegisterLzfFilter), so the user sees the loader's message.
//
// Thread-safety: the library is loaded once (std::call_once); Debian's libhdf5 is thread-safe.
#pragma once

#include "common/status.h"

namespace demian::dataset {

// Loads libhdf5 if not yet done; Ok, or NotFound naming the library and dlerror().
Status Hdf5Status();

}  // namespace demian::dataset
