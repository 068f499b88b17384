# gtest_suites.cmake — run by ctest (a TEST_INCLUDE_FILES script, see demian_gtest_suites in
# CMakeLists.txt): lists the GoogleTest binary TEST_EXECUTABLE's tests and registers one CTest test
# per suite, "<TEST_PREFIX>:<Suite>", running `TEST_EXECUTABLE --gtest_filter=<Suite>.*` in WORKDIR.
# A suite whose every test skipped is reported as skipped. Suites with more tests start first.
if(NOT EXISTS "${TEST_EXECUTABLE}")
  add_test("${TEST_PREFIX}:NOT_BUILT" "${TEST_EXECUTABLE}")
  return()
endif()
execute_process(COMMAND "${TEST_EXECUTABLE}" --gtest_list_tests
  WORKING_DIRECTORY "${WORKDIR}" OUTPUT_VARIABLE listing ERROR_VARIABLE listing_err
  RESULT_VARIABLE rc TIMEOUT 60)
if(NOT rc EQUAL 0)
  message(WARNING "${TEST_EXECUTABLE} --gtest_list_tests failed (${rc}): ${listing_err}")
  add_test("${TEST_PREFIX}:LIST_FAILED" "${TEST_EXECUTABLE}" --gtest_list_tests)
  return()
endif()
string(REPLACE ";" "\\;" listing "${listing}")
string(REPLACE "\n" ";" lines "${listing}")
set(suite "")
set(suites "")  # every include of this script runs in the same ctest scope
foreach(line IN LISTS lines)
  if(line MATCHES "^([^ #][^ ]*)\\.( |$)")  # "Suite." or "Prefix/Suite/0.  # TypeParam = ..."
    set(suite "${CMAKE_MATCH_1}")
    list(APPEND suites "${suite}")
    set(count_${suite} 0)
  elseif(line MATCHES "^  [^ ]" AND NOT suite STREQUAL "")
    math(EXPR count_${suite} "${count_${suite}} + 1")
  endif()
endforeach()
foreach(suite IN LISTS suites)
  set(name "${TEST_PREFIX}:${suite}")
  add_test("${name}" "${TEST_EXECUTABLE}" "--gtest_filter=${suite}.*")
  set_tests_properties("${name}" PROPERTIES
    WORKING_DIRECTORY "${WORKDIR}"
    SKIP_REGULAR_EXPRESSION "\\[  PASSED  \\] 0 tests\\."
    COST "${count_${suite}}")
endforeach()
