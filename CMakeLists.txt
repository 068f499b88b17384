cmake_minimum_required(VERSION 3.25)
project(demian VERSION 0.1.0 LANGUAGES C CXX)

# DeMiAn: one core library (a static library per data-flow stage, linked together as
# demian::core) and the thin `demian` binary. See README.md for the layout.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(DEMIAN_SANITIZE "Build everything with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(DEMIAN_TSAN "Build everything with ThreadSanitizer" OFF)
option(DEMIAN_BUILD_TESTS "Build unit and black-box tests" ON)
option(DEMIAN_BUILD_BENCH "Build benchmarks in bench/" ON)
# Unity builds: each module's sources are compiled in batches of up to 8 files, so the headers
# and templates they share (nlohmann::json, fmt, the std library) are compiled once per batch
# instead of once per file: about half the CPU of a clean build (most of all under ASan + UBSan).
# Names at file scope must therefore be unique within a module. Test sources are batched too:
# each keeps its file-local fixtures and helpers in a namespace named after the file
# (`namespace { namespace lerobot_test {`), so they may reuse names. OFF = one object per source.
option(DEMIAN_UNITY "Compile each module in batches of source files" ON)
set(CMAKE_UNITY_BUILD ${DEMIAN_UNITY})
set(CMAKE_UNITY_BUILD_BATCH_SIZE 8)
# GCC treats a source included into a batch as a header and warns when a class declared in a
# real header (an Impl) holds a type from the source's anonymous namespace; each source is still
# compiled exactly once, so the warning does not apply to batched sources.
if(DEMIAN_UNITY AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-Wno-subobject-linkage)
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# lld links the ~40 executables (tests, tools, benchmarks, each with the whole core library and
# its debug info) several times faster than GNU ld; bootstrap installs it.
option(DEMIAN_LLD "Link with lld when it is installed" ON)
find_program(DEMIAN_LD_LLD ld.lld)
if(DEMIAN_LLD AND DEMIAN_LD_LLD)
  add_link_options(-fuse-ld=lld)
endif()
if(DEMIAN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  # ASan describes every global (string literals included) with pointers: a position-independent
  # test binary carries ~5.6 million relative relocations, and every test process and every
  # `demian` it spawns spends half a second applying them. The sanitizer build is not installed
  # anywhere, so its executables are linked at a fixed address instead.
  add_link_options(-no-pie)
endif()
if(DEMIAN_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

# --- dependencies (scripts/bootstrap installs them) ------------------------------------------
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(msgpack CONFIG REQUIRED)  # Debian's libmsgpack-cxx-dev: target msgpackc-cxx
find_package(mujoco REQUIRED)
find_package(Boost 1.74 REQUIRED)
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libswscale libavutil)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng)
pkg_check_modules(CURL REQUIRED IMPORTED_TARGET libcurl)
pkg_check_modules(HDF5 REQUIRED IMPORTED_TARGET hdf5)
pkg_check_modules(LZF REQUIRED IMPORTED_TARGET liblzf)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
# LibTorch (Debian's libtorch-dev 1.13, CPU): used by src/learn/ and src/learned_instructor/ only.
# A GPU build of LibTorch is found the same way with -DTorch_DIR=<libtorch>/share/cmake/Torch.
find_package(Torch REQUIRED)

set(DEMIAN_DUCKDB_DIR ${CMAKE_SOURCE_DIR}/third_party/duckdb)
if(NOT EXISTS ${DEMIAN_DUCKDB_DIR}/lib/libduckdb.so)
  message(FATAL_ERROR "DuckDB not found in ${DEMIAN_DUCKDB_DIR}: run scripts/bootstrap (make does it for you)")
endif()
add_library(duckdb SHARED IMPORTED)
set_target_properties(duckdb PROPERTIES
  IMPORTED_LOCATION ${DEMIAN_DUCKDB_DIR}/lib/libduckdb.so
  IMPORTED_SONAME libduckdb.so
  INTERFACE_INCLUDE_DIRECTORIES ${DEMIAN_DUCKDB_DIR}/include)
# The installed/built binaries find libduckdb.so beside the build without LD_LIBRARY_PATH.
set(CMAKE_BUILD_RPATH ${DEMIAN_DUCKDB_DIR}/lib)

if(DEMIAN_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

# --- modules ---------------------------------------------------------------------------------
# demian_module(NAME [OUTSIDE_CORE] DEPS <modules...> LIBS <targets...>)
# Builds src/NAME/*.cc (except *_test.cc) into the static library demian_NAME, and
# src/NAME/*_test.cc into the test binary demian_NAME_test, registered with CTest. Every module
# is part of demian::core except an OUTSIDE_CORE one, which only its own binary links.
# demian_gtest_suites(TARGET PREFIX): one CTest test per GoogleTest suite of TARGET, named
# PREFIX:Suite and listed when ctest runs (cmake/gtest_suites.cmake), like gtest_discover_tests'
# PRE_TEST mode but a suite at a time: the tests of a suite share one process, so a suite's
# SetUpTestSuite fixture (a sample dataset annotated into a store, say) is built once rather than
# once per test, and a sanitizer process start (0.3 s; 2 s with LibTorch) is paid once per suite.
# The instruct Pipeline suite: 134 s as 8 processes, 41 s as one.
function(demian_gtest_suites target prefix)
  set(script "${CMAKE_CURRENT_BINARY_DIR}/${target}_suites.cmake")
  file(GENERATE OUTPUT "${script}" CONTENT
"set(TEST_EXECUTABLE \"$<TARGET_FILE:${target}>\")
set(TEST_PREFIX \"${prefix}\")
set(WORKDIR \"${CMAKE_BINARY_DIR}\")
include(\"${CMAKE_SOURCE_DIR}/cmake/gtest_suites.cmake\")
")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${script}")
endfunction()

set(DEMIAN_MODULES "" CACHE INTERNAL "")
function(demian_module name)
  cmake_parse_arguments(M "OUTSIDE_CORE" "" "DEPS;LIBS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/${name}/*.cc)
  file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/${name}/*_test.cc)
  if(tests)
    list(REMOVE_ITEM srcs ${tests})
  endif()
  set(deps)
  foreach(d ${M_DEPS})
    list(APPEND deps demian_${d})
  endforeach()
  if(srcs)
    add_library(demian_${name} STATIC ${srcs})
    set(scope PUBLIC)
  else()  # a stage not written yet
    add_library(demian_${name} INTERFACE)
    set(scope INTERFACE)
  endif()
  target_include_directories(demian_${name} ${scope} ${CMAKE_SOURCE_DIR}/src)
  target_link_libraries(demian_${name} ${scope} ${deps} ${M_LIBS})
  if(NOT M_OUTSIDE_CORE)
    set(DEMIAN_MODULES ${DEMIAN_MODULES} demian_${name} CACHE INTERNAL "")
  endif()
  if(DEMIAN_BUILD_TESTS AND tests)
    add_executable(demian_${name}_test ${tests})
    target_link_libraries(demian_${name}_test PRIVATE demian_${name} demian_testing GTest::gtest GTest::gmock GTest::gtest_main)
    demian_gtest_suites(demian_${name}_test ${name})
  endif()
endfunction()

if(DEMIAN_BUILD_TESTS)
  # Shared test helpers (temp dirs, running the binary, fixture lookup): tests/testing/*.cc
  file(GLOB testing_srcs CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/testing/*.cc)
  list(FILTER testing_srcs EXCLUDE REGEX "fake_policy_server\\.cc$")  # its own library, below
  add_library(demian_testing STATIC ${testing_srcs})
  target_include_directories(demian_testing PUBLIC ${CMAKE_SOURCE_DIR}/src ${CMAKE_SOURCE_DIR}/tests)
  target_link_libraries(demian_testing PUBLIC GTest::gtest nlohmann_json::nlohmann_json Threads::Threads)
  # Defaults for the environment variables testing.h reads (DEMIAN_BIN, ...).
  target_compile_definitions(demian_testing PRIVATE
    DEMIAN_TEST_BUILD_DIR="${CMAKE_BINARY_DIR}" DEMIAN_TEST_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()

# Data-flow order; each module's own dependencies are listed here, nowhere else.
demian_module(common   LIBS nlohmann_json::nlohmann_json fmt::fmt spdlog::spdlog Threads::Threads ${CMAKE_DL_LIBS})
demian_module(sql      DEPS common LIBS duckdb)
# libhdf5 is dlopen'ed by dataset/hdf5_loader.cc on first use (its header and soname are needed here).
demian_module(dataset  DEPS common sql LIBS PkgConfig::LZF PkgConfig::ZSTD PkgConfig::TURBOJPEG)
target_include_directories(demian_dataset PUBLIC ${HDF5_INCLUDE_DIRS})
find_library(hdf5_library NAMES ${HDF5_LIBRARIES} HINTS ${HDF5_LIBRARY_DIRS} NO_DEFAULT_PATH)
execute_process(COMMAND ${CMAKE_OBJDUMP} -p ${hdf5_library} OUTPUT_VARIABLE hdf5_dynamic ERROR_QUIET)
string(REGEX MATCH "SONAME +([^\n ]+)" hdf5_soname_line "${hdf5_dynamic}")
if(NOT CMAKE_MATCH_1)
  message(FATAL_ERROR "cannot read the soname of libhdf5 (${hdf5_library})")
endif()
target_compile_definitions(demian_dataset PRIVATE DEMIAN_HDF5_SONAME="${CMAKE_MATCH_1}")
# FFmpeg is dlopen'ed by video/ffmpeg_loader.cc on first use (only its headers are needed here).
demian_module(video    DEPS common dataset LIBS PkgConfig::TURBOJPEG PkgConfig::PNG)
target_include_directories(demian_video PUBLIC ${FFMPEG_INCLUDE_DIRS})
demian_module(segment  DEPS common dataset)
# OSMesa is dlopen'ed by sample/render.cc on first use (only its header is needed here).
demian_module(sample   DEPS common sql dataset video LIBS mujoco::mujoco ${CMAKE_DL_LIBS})
target_include_directories(demian_sample PRIVATE ${OSMESA_INCLUDE_DIRS})
demian_module(store    DEPS common sql segment)
# libcurl is dlopen'ed by backend/curl_loader.cc on first use (only its header is needed here).
demian_module(backend  DEPS common dataset segment video LIBS PkgConfig::TURBOJPEG)
target_include_directories(demian_backend PUBLIC ${CURL_INCLUDE_DIRS})
demian_module(annotate DEPS common dataset video segment store backend)
demian_module(export   DEPS common sql dataset store)
demian_module(instruct DEPS common sql dataset video store backend results)
demian_module(serve    DEPS common video backend instruct LIBS Boost::boost msgpackc-cxx)
demian_module(results  DEPS common sql store annotate)
demian_module(view     DEPS common sql dataset video segment store)
# The viewer's page style and script: data files compiled into demian_view (cmake/embed.cmake).
add_custom_command(OUTPUT ${CMAKE_BINARY_DIR}/generated/view_assets.cc
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_BINARY_DIR}/generated/view_assets.cc -DNAMESPACE=demian::view
          -DINCLUDE=view/assets.h
          "-DFILES=PageCss=${CMAKE_SOURCE_DIR}/src/view/page.css|PageJs=${CMAKE_SOURCE_DIR}/src/view/page.js"
          -P ${CMAKE_SOURCE_DIR}/cmake/embed.cmake
  DEPENDS ${CMAKE_SOURCE_DIR}/src/view/page.css ${CMAKE_SOURCE_DIR}/src/view/page.js ${CMAKE_SOURCE_DIR}/cmake/embed.cmake
  VERBATIM)
target_sources(demian_view PRIVATE ${CMAKE_BINARY_DIR}/generated/view_assets.cc)
# Closed-loop evaluation: the sample world driven by a policy over the openpi protocol.
demian_module(rollout  DEPS common dataset video segment sample backend results serve)

# The fake openpi policy server (serve tests, tools/fake_policy_server, the serve benchmark):
# test code, so it lives in tests/testing/ and stays out of libdemian_serve.
add_library(demian_fake_policy_server STATIC ${CMAKE_SOURCE_DIR}/tests/testing/fake_policy_server.cc)
target_include_directories(demian_fake_policy_server PUBLIC ${CMAKE_SOURCE_DIR}/src ${CMAKE_SOURCE_DIR}/tests)
target_link_libraries(demian_fake_policy_server PUBLIC demian_serve)
if(TARGET demian_serve_test)
  target_link_libraries(demian_serve_test PRIVATE demian_fake_policy_server)
endif()

# Training and serving the VLA: LibTorch stays inside src/learn/ (and src/learned_instructor/,
# below) and the demian-learn binary.
# LibTorch and its ~280 shared libraries take about a second to load (three under ASan), so the
# demian binary does not link them: `demian train` / `demian policy` exec demian-learn.
demian_module(learn    OUTSIDE_CORE DEPS common sql dataset video serve)
target_link_libraries(demian_learn PRIVATE torch)
# One batch for the whole module: <torch/torch.h> alone takes ~22 s to compile under ASan + UBSan.
set_target_properties(demian_learn PROPERTIES UNITY_BUILD_BATCH_SIZE 0)
if(TARGET demian_learn_test)
  # demian_sample: the decoded-frames-vs-renders check (learn_test.cc).
  target_link_libraries(demian_learn_test PRIVATE torch demian_fake_policy_server demian_sample)
endif()
# The learned instructor (`demian train-instructor`, `instructor-server`, `evaluate-instructor`):
# a second LibTorch model, built from the VLA's modules (learn/nn.h) and linked, like them, into
# demian-learn only.
demian_module(learned_instructor OUTSIDE_CORE DEPS common video backend learn LIBS Boost::boost)
target_link_libraries(demian_learned_instructor PRIVATE torch)
set_target_properties(demian_learned_instructor PROPERTIES UNITY_BUILD_BATCH_SIZE 0)
if(TARGET demian_learned_instructor_test)
  target_link_libraries(demian_learned_instructor_test PRIVATE torch demian_fake_policy_server)
endif()

# The source tree's absolute path is compiled into one file only (common/paths.cc, the
# DataDir() default), so every other object is independent of where the tree is checked out.
set_source_files_properties(${CMAKE_SOURCE_DIR}/src/common/paths.cc PROPERTIES
  COMPILE_DEFINITIONS DEMIAN_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

add_library(demian_core INTERFACE)
target_link_libraries(demian_core INTERFACE ${DEMIAN_MODULES})
add_library(demian::core ALIAS demian_core)

# --- the binary ------------------------------------------------------------------------------
# src/cli/learn/*.cc are the commands of demian-learn; src/cli/*.cc those of demian (main.cc is
# both binaries' entry point).
file(GLOB cli_srcs CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/cli/*.cc)
file(GLOB cli_learn_srcs CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/cli/learn/*.cc)
add_executable(demian ${cli_srcs})
target_link_libraries(demian PRIVATE demian_core CLI11::CLI11)
target_include_directories(demian PRIVATE ${CMAKE_SOURCE_DIR}/src)
add_executable(demian-learn ${CMAKE_SOURCE_DIR}/src/cli/main.cc ${cli_learn_srcs})
target_link_libraries(demian-learn PRIVATE demian_core demian_learn demian_learned_instructor CLI11::CLI11)
target_include_directories(demian-learn PRIVATE ${CMAKE_SOURCE_DIR}/src)

# Black-box tests depend on the binaries being current.
foreach(m ${DEMIAN_MODULES} demian_learn demian_learned_instructor)
  if(TARGET ${m}_test)
    add_dependencies(${m}_test demian demian-learn)
  endif()
endforeach()

# Fake peers and tools used by tests and benchmarks: tools/*.cc, one executable each.
file(GLOB tool_srcs CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tools/*.cc)
foreach(t ${tool_srcs})
  get_filename_component(tn ${t} NAME_WE)
  add_executable(${tn} ${t})
  target_link_libraries(${tn} PRIVATE demian_core demian_fake_policy_server CLI11::CLI11)
  foreach(m ${DEMIAN_MODULES})
    if(TARGET ${m}_test)
      add_dependencies(${m}_test ${tn})
    endif()
  endforeach()
endforeach()

if(DEMIAN_BUILD_BENCH)
  file(GLOB bench_srcs CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/bench/*.cc)
  if(bench_srcs)
    find_package(benchmark REQUIRED)
    foreach(b ${bench_srcs})
      get_filename_component(bn ${b} NAME_WE)
      add_executable(${bn} ${b})
      target_link_libraries(${bn} PRIVATE demian_core demian_fake_policy_server benchmark::benchmark CLI11::CLI11)
    endforeach()
    target_link_libraries(learn_bench PRIVATE demian_learn)
    target_link_libraries(instructor_bench PRIVATE demian_learned_instructor)
  endif()
endif()

if(DEMIAN_BUILD_TESTS)
  # scripts/experiment parses (bash -n), answers --help and refuses an unknown option (exit 2).
  # The run itself takes minutes even with --quick (docs/experiment.md); its pieces are tested
  # in demian_results_test (report intervals, attention figure) and demian_learn_test (attention).
  add_test(NAME experiment_script
    COMMAND bash -c "bash -n scripts/experiment && bash scripts/experiment --help > /dev/null && { bash scripts/experiment --no-such-option 2> /dev/null; test $? -eq 2; }"
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
endif()
