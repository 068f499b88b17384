# The Zarr v3 reader's metadata, shard-index and codec decoding (dataset/zarr.h) links libzstd.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
demian_fuzz(zarr_fuzz dataset/zarr.cc common/base64.cc common/status.cc)
target_link_libraries(zarr_fuzz PRIVATE PkgConfig::ZSTD)
