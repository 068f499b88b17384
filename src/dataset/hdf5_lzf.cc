#include "dataset/hdf5_lzf.h"

#include <cerrno>
#include <mutex>

#include <hdf5.h>
#include <lzf.h>

#include "dataset/hdf5_loader.h"

namespace demian::dataset {
namespace {

// h5py's filter version; written into cd_values[0] like h5py does so files we write read back
// in h5py unchanged.
constexpr unsigned kH5pyLzfVersion = 4;

// Records the uncompressed chunk size so decompression can allocate once.
herr_t SetLocal(hid_t dcpl, hid_t type, hid_t /*space*/) {
  unsigned flags = 0;
  size_t nelements = 8;
  unsigned values[8] = {};
  if (H5Pget_filter_by_id2(dcpl, kLzfFilterId, &flags, &nelements, values, 0, nullptr, nullptr) < 0) return -1;
  if (nelements < 3) nelements = 3;
  values[0] = kH5pyLzfVersion;
  values[1] = LZF_VERSION;
  hsize_t dims[32];
  int rank = H5Pget_chunk(dcpl, 32, dims);
  if (rank < 0) return -1;
  size_t type_size = H5Tget_size(type);
  if (type_size == 0) return -1;
  hsize_t bytes = type_size;
  for (int i = 0; i < rank; ++i) bytes *= dims[i];
  values[2] = bytes > 0xFFFFFFFFull ? 0 : static_cast<unsigned>(bytes);
  return H5Pmodify_filter(dcpl, kLzfFilterId, flags, nelements, values);
}

size_t Filter(unsigned flags, size_t cd_nelmts, const unsigned cd_values[], size_t nbytes, size_t* buf_size,
              void** buf) {
  if (flags & H5Z_FLAG_REVERSE) {
    size_t out_size = (cd_nelmts >= 3 && cd_values[2] != 0) ? cd_values[2] : *buf_size;
    if (out_size == 0) out_size = 1;
    for (;;) {
      if (out_size > kMaxLzfChunkBytes) return 0;
      void* out = H5allocate_memory(out_size, false);
      if (!out) return 0;
      errno = 0;
      unsigned n = lzf_decompress(*buf, static_cast<unsigned>(nbytes), out, static_cast<unsigned>(out_size));
      if (n > 0) {
        H5free_memory(*buf);
        *buf = out;
        *buf_size = out_size;
        return n;
      }
      H5free_memory(out);
      // E2BIG: the chunk is bigger than guessed (no size recorded); anything else is corrupt.
      if (errno != E2BIG) return 0;
      out_size += *buf_size > 0 ? *buf_size : out_size;
    }
  }
  if (nbytes == 0 || nbytes > 0xFFFFFFFFull) return 0;
  size_t out_size = nbytes;
  void* out = H5allocate_memory(out_size, false);
  if (!out) return 0;
  unsigned n = lzf_compress(*buf, static_cast<unsigned>(nbytes), out, static_cast<unsigned>(out_size));
  if (n == 0) {  // would not shrink
    H5free_memory(out);
    return 0;
  }
  H5free_memory(*buf);
  *buf = out;
  *buf_size = out_size;
  return n;
}

const H5Z_class2_t kLzfClass = {
    H5Z_CLASS_T_VERS, static_cast<H5Z_filter_t>(kLzfFilterId), 1, 1, "lzf", nullptr, SetLocal, Filter,
};

}  // namespace

Status RegisterLzfFilter() {
  // Every reader and writer registers the filter before its first file: the place to load
  // libhdf5 (hdf5_loader.h) and report a missing one.
  DEMIAN_RETURN_IF_ERROR(Hdf5Status());
  static std::once_flag once;
  static herr_t result = 0;
  std::call_once(once, [] {
    if (H5Zfilter_avail(kLzfFilterId) > 0) return;  // e.g. loaded as a plugin already
    result = H5Zregister(&kLzfClass);
  });
  if (result < 0) return Status::Internal("libhdf5 refused to register the LZF filter (id 32000)");
  return Status::Ok();
}

}  // namespace demian::dataset
