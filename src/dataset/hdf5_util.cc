#include "dataset/hdf5_util.h"

#include <algorithm>

namespace demian::dataset {
namespace {
constexpr size_t kMaxAttributeBytes = 64u << 20;
}  // namespace

void QuietHdf5() {
  thread_local bool quiet = false;
  if (!quiet) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    quiet = true;
  }
}

bool HasLink(hid_t loc, const std::string& name) {
  // H5Lexists fails (rather than answering false) when an intermediate group is missing, so
  // check each prefix of a path.
  size_t pos = 0;
  while (true) {
    size_t slash = name.find('/', pos);
    std::string prefix = name.substr(0, slash);
    if (!prefix.empty() && H5Lexists(loc, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    if (slash == std::string::npos) return !prefix.empty();
    pos = slash + 1;
  }
}

std::vector<std::string> LinkNames(hid_t group, size_t limit) {
  std::vector<std::string> out;
  H5G_info_t gi;
  if (H5Gget_info(group, &gi) < 0) return out;
  for (hsize_t i = 0; i < gi.nlinks && out.size() < limit; ++i) {
    char name[256];
    ssize_t n = H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, i, name, sizeof name, H5P_DEFAULT);
    if (n <= 0 || n >= static_cast<ssize_t>(sizeof name)) continue;
    out.emplace_back(name, static_cast<size_t>(n));
  }
  return out;
}

std::optional<std::string> StringAttribute(hid_t obj, const char* name) {
  if (H5Aexists(obj, name) <= 0) return std::nullopt;
  Hid attr(H5Aopen(obj, name, H5P_DEFAULT));
  if (!attr.ok()) return std::nullopt;
  Hid type(H5Aget_type(attr.get()));
  Hid space(H5Aget_space(attr.get()));
  if (!type.ok() || !space.ok() || H5Tget_class(type.get()) != H5T_STRING) return std::nullopt;
  if (H5Sget_simple_extent_npoints(space.get()) != 1) return std::nullopt;
  if (H5Tis_variable_str(type.get()) > 0) {
    Hid mem(H5Tcopy(H5T_C_S1));
    H5Tset_size(mem.get(), H5T_VARIABLE);
    H5Tset_cset(mem.get(), H5Tget_cset(type.get()));
    char* text = nullptr;
    if (H5Aread(attr.get(), mem.get(), &text) < 0 || text == nullptr) return std::nullopt;
    std::string out(text);
    H5free_memory(text);
    return out;
  }
  size_t size = H5Tget_size(type.get());
  if (size == 0 || size > kMaxAttributeBytes) return std::nullopt;
  std::string out(size, '\0');
  Hid mem(H5Tcopy(type.get()));
  if (H5Aread(attr.get(), mem.get(), out.data()) < 0) return std::nullopt;
  out.resize(std::min(out.find('\0'), out.size()));
  return out;
}

std::optional<int64_t> IntAttribute(hid_t obj, const char* name) {
  if (H5Aexists(obj, name) <= 0) return std::nullopt;
  Hid attr(H5Aopen(obj, name, H5P_DEFAULT));
  Hid type(H5Aget_type(attr.get()));
  Hid space(H5Aget_space(attr.get()));
  if (!type.ok() || !space.ok() || H5Tget_class(type.get()) != H5T_INTEGER) return std::nullopt;
  if (H5Sget_simple_extent_npoints(space.get()) != 1) return std::nullopt;
  int64_t v = 0;
  if (H5Aread(attr.get(), H5T_NATIVE_INT64, &v) < 0) return std::nullopt;
  return v;
}

Result<Shape> DatasetShape(hid_t loc, const std::string& name, const std::string& where) {
  Hid d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT));
  if (!d.ok()) return Status::Corrupt(where + ": not a dataset");
  Hid space(H5Dget_space(d.get()));
  Hid type(H5Dget_type(d.get()));
  int rank = space.ok() ? H5Sget_simple_extent_ndims(space.get()) : -1;
  if (rank < 0 || rank > 8 || !type.ok()) return Status::Corrupt(where + ": unreadable dataspace");
  Shape s;
  s.dims.resize(static_cast<size_t>(rank));
  H5Sget_simple_extent_dims(space.get(), s.dims.data(), nullptr);
  s.type_class = H5Tget_class(type.get());
  s.type_size = H5Tget_size(type.get());
  s.variable_string = s.type_class == H5T_STRING && H5Tis_variable_str(type.get()) > 0;
  return s;
}

std::string DimsText(const std::vector<hsize_t>& dims) {
  std::string s = "[";
  for (size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  return s + "]";
}

}  // namespace demian::dataset
