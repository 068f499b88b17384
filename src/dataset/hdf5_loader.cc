// libhdf5 loaded on first use (hdf5_loader.h). Each DEMIAN_H5 line defines one HDF5 function
// with the signature hdf5.h declares (a mismatch is a compile error: the header is included
// above) and forwards it to the symbol of the loaded library.
#include "dataset/hdf5_loader.h"

#include <hdf5.h>

#include <mutex>

#include "common/lazy_library.h"

#ifndef DEMIAN_HDF5_SONAME
#error "DEMIAN_HDF5_SONAME (the soname of the libhdf5 built against) must be defined by the build"
#endif

namespace demian::dataset {
namespace {

const LazyLibrary& Hdf5() {
  static const LazyLibrary lib(DEMIAN_HDF5_SONAME, "libhdf5", "Debian: apt-get install libhdf5-103-1");
  return lib;
}

void* Symbol(const char* name) { return Hdf5().Symbol(name); }

}  // namespace

Status Hdf5Status() { return Hdf5().status(); }

}  // namespace demian::dataset

extern "C" {

// The library's global ids that hdf5.h's macros read after calling H5open(); ours, filled in
// from the library's by the H5open below. Only the ones DeMiAn's code names.
hid_t H5T_NATIVE_DOUBLE_g = H5I_INVALID_HID;
hid_t H5T_NATIVE_FLOAT_g = H5I_INVALID_HID;
hid_t H5T_NATIVE_INT64_g = H5I_INVALID_HID;
hid_t H5T_NATIVE_INT8_g = H5I_INVALID_HID;
hid_t H5T_NATIVE_UINT8_g = H5I_INVALID_HID;
hid_t H5T_C_S1_g = H5I_INVALID_HID;
hid_t H5T_STD_U8LE_g = H5I_INVALID_HID;
hid_t H5T_STD_I64LE_g = H5I_INVALID_HID;
hid_t H5T_IEEE_F32LE_g = H5I_INVALID_HID;
hid_t H5P_CLS_DATASET_CREATE_ID_g = H5I_INVALID_HID;

herr_t H5open(void) {
  using Fn = herr_t (*)(void);
  static const Fn fn = reinterpret_cast<Fn>(::demian::dataset::Symbol("H5open"));
  if (!fn) return -1;
  const herr_t rc = fn();
  if (rc < 0) return rc;
  static std::once_flag copied;
  std::call_once(copied, [] {
    struct Global {
      const char* name;
      hid_t* ours;
    };
    const Global globals[] = {
        {"H5T_NATIVE_DOUBLE_g", &H5T_NATIVE_DOUBLE_g}, {"H5T_NATIVE_FLOAT_g", &H5T_NATIVE_FLOAT_g},
        {"H5T_NATIVE_INT64_g", &H5T_NATIVE_INT64_g},   {"H5T_NATIVE_INT8_g", &H5T_NATIVE_INT8_g},
        {"H5T_NATIVE_UINT8_g", &H5T_NATIVE_UINT8_g},   {"H5T_C_S1_g", &H5T_C_S1_g},
        {"H5T_STD_U8LE_g", &H5T_STD_U8LE_g},           {"H5T_STD_I64LE_g", &H5T_STD_I64LE_g},
        {"H5T_IEEE_F32LE_g", &H5T_IEEE_F32LE_g},       {"H5P_CLS_DATASET_CREATE_ID_g", &H5P_CLS_DATASET_CREATE_ID_g},
    };
    for (const Global& g : globals)
      if (const auto* theirs = static_cast<const hid_t*>(::demian::dataset::Symbol(g.name))) *g.ours = *theirs;
  });
  return rc;
}

#define DEMIAN_H5(ret, name, params, args, fail)                                            \
  ret name params {                                                                         \
    using Fn = ret(*) params;                                                               \
    static const Fn fn = reinterpret_cast<Fn>(::demian::dataset::Symbol(#name));            \
    if (!fn) return fail;                                                                   \
    return fn args;                                                                         \
  }

DEMIAN_H5(htri_t, H5Fis_hdf5, (const char *filename), (filename), -1)
DEMIAN_H5(hid_t, H5Fopen, (const char *filename, unsigned flags, hid_t fapl_id), (filename, flags, fapl_id), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Fcreate, (const char *filename, unsigned flags, hid_t fcpl_id, hid_t fapl_id), (filename, flags, fcpl_id, fapl_id), H5I_INVALID_HID)
DEMIAN_H5(herr_t, H5Fclose, (hid_t file_id), (file_id), -1)
DEMIAN_H5(hid_t, H5Gopen2, (hid_t loc_id, const char *name, hid_t gapl_id), (loc_id, name, gapl_id), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Gcreate2, (hid_t loc_id, const char *name, hid_t lcpl_id, hid_t gcpl_id, hid_t gapl_id), (loc_id, name, lcpl_id, gcpl_id, gapl_id), H5I_INVALID_HID)
DEMIAN_H5(herr_t, H5Gclose, (hid_t group_id), (group_id), -1)
DEMIAN_H5(herr_t, H5Gget_info, (hid_t loc_id, H5G_info_t *ginfo), (loc_id, ginfo), -1)
DEMIAN_H5(htri_t, H5Lexists, (hid_t loc_id, const char *name, hid_t lapl_id), (loc_id, name, lapl_id), -1)
DEMIAN_H5(herr_t, H5Ldelete, (hid_t loc_id, const char *name, hid_t lapl_id), (loc_id, name, lapl_id), -1)
DEMIAN_H5(ssize_t, H5Lget_name_by_idx, (hid_t loc_id, const char *group_name, H5_index_t idx_type, H5_iter_order_t order, hsize_t n, char *name, size_t size, hid_t lapl_id), (loc_id, group_name, idx_type, order, n, name, size, lapl_id), -1)
DEMIAN_H5(hid_t, H5Dopen2, (hid_t loc_id, const char *name, hid_t dapl_id), (loc_id, name, dapl_id), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Dcreate2, (hid_t loc_id, const char *name, hid_t type_id, hid_t space_id, hid_t lcpl_id, hid_t dcpl_id, hid_t dapl_id), (loc_id, name, type_id, space_id, lcpl_id, dcpl_id, dapl_id), H5I_INVALID_HID)
DEMIAN_H5(herr_t, H5Dclose, (hid_t dset_id), (dset_id), -1)
DEMIAN_H5(herr_t, H5Dread, (hid_t dset_id, hid_t mem_type_id, hid_t mem_space_id, hid_t file_space_id, hid_t dxpl_id, void *buf), (dset_id, mem_type_id, mem_space_id, file_space_id, dxpl_id, buf), -1)
DEMIAN_H5(herr_t, H5Dwrite, (hid_t dset_id, hid_t mem_type_id, hid_t mem_space_id, hid_t file_space_id, hid_t dxpl_id, const void *buf), (dset_id, mem_type_id, mem_space_id, file_space_id, dxpl_id, buf), -1)
DEMIAN_H5(hid_t, H5Dget_space, (hid_t dset_id), (dset_id), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Dget_type, (hid_t dset_id), (dset_id), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Dget_create_plist, (hid_t dset_id), (dset_id), H5I_INVALID_HID)
DEMIAN_H5(hsize_t, H5Dget_storage_size, (hid_t dset_id), (dset_id), 0)
DEMIAN_H5(herr_t, H5Dvlen_reclaim, (hid_t type_id, hid_t space_id, hid_t dxpl_id, void *buf), (type_id, space_id, dxpl_id, buf), -1)
DEMIAN_H5(htri_t, H5Aexists, (hid_t obj_id, const char *attr_name), (obj_id, attr_name), -1)
DEMIAN_H5(hid_t, H5Aopen, (hid_t obj_id, const char *attr_name, hid_t aapl_id), (obj_id, attr_name, aapl_id), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Acreate2, (hid_t loc_id, const char *attr_name, hid_t type_id, hid_t space_id, hid_t acpl_id, hid_t aapl_id), (loc_id, attr_name, type_id, space_id, acpl_id, aapl_id), H5I_INVALID_HID)
DEMIAN_H5(herr_t, H5Aclose, (hid_t attr_id), (attr_id), -1)
DEMIAN_H5(herr_t, H5Aread, (hid_t attr_id, hid_t type_id, void *buf), (attr_id, type_id, buf), -1)
DEMIAN_H5(herr_t, H5Awrite, (hid_t attr_id, hid_t type_id, const void *buf), (attr_id, type_id, buf), -1)
DEMIAN_H5(hid_t, H5Aget_type, (hid_t attr_id), (attr_id), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Aget_space, (hid_t attr_id), (attr_id), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Screate, (H5S_class_t type), (type), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Screate_simple, (int rank, const hsize_t dims[], const hsize_t maxdims[]), (rank, dims, maxdims), H5I_INVALID_HID)
DEMIAN_H5(herr_t, H5Sclose, (hid_t space_id), (space_id), -1)
DEMIAN_H5(int, H5Sget_simple_extent_ndims, (hid_t space_id), (space_id), -1)
DEMIAN_H5(int, H5Sget_simple_extent_dims, (hid_t space_id, hsize_t dims[], hsize_t maxdims[]), (space_id, dims, maxdims), -1)
DEMIAN_H5(hssize_t, H5Sget_simple_extent_npoints, (hid_t space_id), (space_id), -1)
DEMIAN_H5(herr_t, H5Sselect_hyperslab, (hid_t space_id, H5S_seloper_t op, const hsize_t start[], const hsize_t stride[], const hsize_t count[], const hsize_t block[]), (space_id, op, start, stride, count, block), -1)
DEMIAN_H5(hid_t, H5Tcopy, (hid_t type_id), (type_id), H5I_INVALID_HID)
DEMIAN_H5(herr_t, H5Tclose, (hid_t type_id), (type_id), -1)
DEMIAN_H5(herr_t, H5Tset_size, (hid_t type_id, size_t size), (type_id, size), -1)
DEMIAN_H5(size_t, H5Tget_size, (hid_t type_id), (type_id), 0)
DEMIAN_H5(H5T_class_t, H5Tget_class, (hid_t type_id), (type_id), H5T_NO_CLASS)
DEMIAN_H5(herr_t, H5Tset_cset, (hid_t type_id, H5T_cset_t cset), (type_id, cset), -1)
DEMIAN_H5(H5T_cset_t, H5Tget_cset, (hid_t type_id), (type_id), H5T_CSET_ERROR)
DEMIAN_H5(htri_t, H5Tis_variable_str, (hid_t type_id), (type_id), -1)
DEMIAN_H5(hid_t, H5Tenum_create, (hid_t base_id), (base_id), H5I_INVALID_HID)
DEMIAN_H5(herr_t, H5Tenum_insert, (hid_t type, const char *name, const void *value), (type, name, value), -1)
DEMIAN_H5(hid_t, H5Tget_native_type, (hid_t type_id, H5T_direction_t direction), (type_id, direction), H5I_INVALID_HID)
DEMIAN_H5(hid_t, H5Pcreate, (hid_t cls_id), (cls_id), H5I_INVALID_HID)
DEMIAN_H5(herr_t, H5Pclose, (hid_t plist_id), (plist_id), -1)
DEMIAN_H5(herr_t, H5Pset_chunk, (hid_t plist_id, int ndims, const hsize_t dim[]), (plist_id, ndims, dim), -1)
DEMIAN_H5(int, H5Pget_chunk, (hid_t plist_id, int max_ndims, hsize_t dim[]), (plist_id, max_ndims, dim), -1)
DEMIAN_H5(herr_t, H5Pset_deflate, (hid_t plist_id, unsigned level), (plist_id, level), -1)
DEMIAN_H5(herr_t, H5Pset_filter, (hid_t plist_id, H5Z_filter_t filter, unsigned int flags, size_t cd_nelmts, const unsigned int c_values[]), (plist_id, filter, flags, cd_nelmts, c_values), -1)
DEMIAN_H5(herr_t, H5Pmodify_filter, (hid_t plist_id, H5Z_filter_t filter, unsigned int flags, size_t cd_nelmts, const unsigned int cd_values[]), (plist_id, filter, flags, cd_nelmts, cd_values), -1)
DEMIAN_H5(herr_t, H5Pget_filter_by_id2, (hid_t plist_id, H5Z_filter_t filter_id, unsigned int *flags, size_t *cd_nelmts, unsigned cd_values[], size_t namelen, char name[], unsigned *filter_config), (plist_id, filter_id, flags, cd_nelmts, cd_values, namelen, name, filter_config), -1)
DEMIAN_H5(herr_t, H5Zregister, (const void *cls), (cls), -1)
DEMIAN_H5(htri_t, H5Zfilter_avail, (H5Z_filter_t id), (id), -1)
DEMIAN_H5(herr_t, H5Eset_auto2, (hid_t estack_id, H5E_auto2_t func, void *client_data), (estack_id, func, client_data), -1)
DEMIAN_H5(int, H5Idec_ref, (hid_t id), (id), -1)
DEMIAN_H5(void*, H5allocate_memory, (size_t size, hbool_t clear), (size, clear), nullptr)
DEMIAN_H5(herr_t, H5free_memory, (void *mem), (mem), -1)
DEMIAN_H5(herr_t, H5check_version, (unsigned majnum, unsigned minnum, unsigned relnum), (majnum, minnum, relnum), -1)

}  // extern "C"
