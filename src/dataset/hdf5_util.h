// hdf5_util.h — small libhdf5 helpers shared by the HDF5 readers (hdf5.cc: robomimic/RoboCasa,
// molmobot.cc: MolmoBot trajectories) and the MolmoBot sample writer. Internal to DeMiAn.
//
// Hid owns one HDF5 identifier of any kind (file, group, dataset, attribute, space, type) and
// releases it on destruction. The other functions read metadata without printing libhdf5's error
// stack (QuietHdf5 turns it off for the calling thread; errors become Status values).
//
// Thread-safety: Debian's libhdf5 is built thread-safe and serialises calls internally; these
// helpers add no shared state (QuietHdf5 is per thread).
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/status.h"

namespace demian::dataset {

class Hid {
 public:
  Hid() = default;
  explicit Hid(hid_t id) : id_(id) {}
  ~Hid() { Reset(); }
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;
  Hid(Hid&& o) noexcept : id_(o.id_) { o.id_ = H5I_INVALID_HID; }
  Hid& operator=(Hid&& o) noexcept {
    if (this != &o) {
      Reset();
      id_ = o.id_;
      o.id_ = H5I_INVALID_HID;
    }
    return *this;
  }
  bool ok() const { return id_ >= 0; }
  hid_t get() const { return id_; }

 private:
  void Reset() {
    if (id_ >= 0) H5Idec_ref(id_);
    id_ = H5I_INVALID_HID;
  }
  hid_t id_ = H5I_INVALID_HID;
};

// Turns off libhdf5's automatic error printing for the calling thread.
void QuietHdf5();

// True when `name` (a path relative to `loc`; every intermediate link must exist) is a link.
bool HasLink(hid_t loc, const std::string& name);

// Names of the links directly in group `group` (at most `limit`; names longer than 255 bytes are
// skipped), in name order. Empty when the group cannot be read.
std::vector<std::string> LinkNames(hid_t group, size_t limit);

// A scalar (or one-element) string attribute, fixed or variable length; nullopt when absent or
// not a string. Fixed-length values stop at the first NUL. At most 64 MiB.
std::optional<std::string> StringAttribute(hid_t obj, const char* name);
// A scalar integer attribute; nullopt when absent or not an integer.
std::optional<int64_t> IntAttribute(hid_t obj, const char* name);

struct Shape {
  std::vector<hsize_t> dims;
  H5T_class_t type_class = H5T_NO_CLASS;
  size_t type_size = 0;
  bool variable_string = false;  // a variable-length string type
};

// Shape and element type of dataset `name` under `loc`. kCorrupt (naming `where`) when it is not
// a dataset or its dataspace is unreadable.
Result<Shape> DatasetShape(hid_t loc, const std::string& name, const std::string& where);

// "[3, 4]".
std::string DimsText(const std::vector<hsize_t>& dims);

}  // namespace demian::dataset
