// hdf5_lzf.h — the LZF compression filter (HDF5 filter id 32000) that h5py writes.
//
// robomimic/RoboCasa and MolmoBot files are written by h5py, which offers `compression="lzf"`
// through its own filter plugin; libhdf5 cannot read such chunks unless the filter is
// registered in the process. This is a compatible reimplementation over liblzf:
//   cd_values (as h5py's set_local writes them): [0] h5py filter version, [1] LZF_VERSION,
//   [2] uncompressed chunk size in bytes (0 or absent: unknown; decompression then grows its
//   buffer until the chunk fits, up to kMaxLzfChunkBytes).
// Compression is provided too (tests write LZF files with it); a chunk that does not shrink
// fails the filter, which HDF5 stores uncompressed when the filter is optional, as h5py does.
//
// Thread-safety: RegisterLzfFilter may be called from any thread, any number of times; the
// registration happens once per process.
#pragma once

#include <cstddef>

#include "common/status.h"

namespace demian::dataset {

inline constexpr int kLzfFilterId = 32000;
// Largest chunk the decompressor will produce: bounds memory on corrupt files.
inline constexpr size_t kMaxLzfChunkBytes = size_t{1} << 30;

// Registers the filter with libhdf5. kInternal if libhdf5 refuses.
Status RegisterLzfFilter();

}  // namespace demian::dataset
