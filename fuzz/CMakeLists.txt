# libFuzzer targets, built with clang by scripts/fuzz (not part of the main build).
# demian_fuzz(NAME SOURCES...) builds fuzz/NAME.cc plus the listed project sources (paths
# relative to src/) with -fsanitize=fuzzer,address,undefined. Keep each parser's sources
# self-contained enough to build here (header-only deps: nlohmann_json, msgpack-cxx).
cmake_minimum_required(VERSION 3.25)
project(demian_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(SRC ${CMAKE_CURRENT_SOURCE_DIR}/../src)
find_package(nlohmann_json REQUIRED)
find_package(msgpack CONFIG REQUIRED)
function(demian_fuzz name)
  set(files ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cc)
  foreach(s ${ARGN})
    list(APPEND files ${SRC}/${s})
  endforeach()
  add_executable(${name} ${files})
  target_include_directories(${name} PRIVATE ${SRC})
  target_compile_options(${name} PRIVATE -g -O1 -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE nlohmann_json::nlohmann_json msgpackc-cxx)
endfunction()

# One line per target:
# demian_fuzz(reply_fuzz backend/reply.cc common/status.cc)
file(GLOB fuzz_lists ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(f ${fuzz_lists})
  include(${f})
endforeach()
