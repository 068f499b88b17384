#include "common/lazy_library.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace demian {
namespace {
namespace lazy_library_test {

using ::testing::HasSubstr;

TEST(LazyLibrary, MissingLibraryIsNotFoundNamingItAndHowToGetIt) {
  const LazyLibrary lib("libdemian-no-such-library.so.7", "the test library", "apt-get install nothing");
  Status s = lib.status();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_THAT(s.message(), HasSubstr("cannot load the test library (libdemian-no-such-library.so.7)"));
  EXPECT_THAT(s.message(), HasSubstr("apt-get install nothing"));
  EXPECT_EQ(lib.Symbol("anything"), nullptr);
  EXPECT_FALSE(lib.status().ok());  // loaded once: the same answer again
}

TEST(LazyLibrary, LoadsOnceAndFindsItsSymbols) {
  const LazyLibrary lib("libm.so.6", "libm", "part of libc6");
  EXPECT_TRUE(lib.status().ok()) << lib.status().ToString();
  auto* cosine = reinterpret_cast<double (*)(double)>(lib.Symbol("cos"));
  ASSERT_NE(cosine, nullptr);
  EXPECT_DOUBLE_EQ(cosine(0.0), 1.0);
  EXPECT_EQ(lib.Symbol("demian_no_such_symbol"), nullptr);
}

}  // namespace lazy_library_test
}  // namespace
}  // namespace demian
