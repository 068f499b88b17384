# msgpack-cxx's CMake target links Boost::boost, so the fuzz project needs Boost found.
find_package(Boost 1.74 REQUIRED)
demian_fuzz(msgpack_fuzz serve/openpi_codec.cc common/status.cc)
