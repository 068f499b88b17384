#include "sql/duck.h"

#include <gtest/gtest.h>

#include "testing/testing.h"

namespace demian::sql {
namespace {
namespace duck_test {

TEST(Duck, ScalarsListsAndNulls) {
  auto con = Connection::Open(":memory:");
  ASSERT_TRUE(con.ok()) << con.status().ToString();
  auto t = con->Query(
      "SELECT 1::TINYINT AS a, 2.5::FLOAT AS b, 'a longer string than twelve' AS s, 'x' AS s2, "
      "NULL::INTEGER AS n, [1.5, 2.5]::DOUBLE[] AS l, [1,2,3]::FLOAT[3] AS arr, ['p','q'] AS sl, true AS flag");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  ASSERT_EQ(t->rows(), 1u);
  EXPECT_EQ(t->Int(0, 0), 1);
  EXPECT_DOUBLE_EQ(t->Double(1, 0), 2.5);
  EXPECT_EQ(t->String(2, 0), "a longer string than twelve");
  EXPECT_EQ(t->String(3, 0), "x");
  EXPECT_TRUE(t->IsNull(4, 0));
  auto [p, n] = t->DoubleList(5, 0);
  ASSERT_EQ(n, 2u);
  EXPECT_DOUBLE_EQ(p[1], 2.5);
  auto [q, m] = t->DoubleList(6, 0);
  ASSERT_EQ(m, 3u);
  EXPECT_DOUBLE_EQ(q[2], 3.0);
  EXPECT_EQ(t->StringList(7, 0), (std::vector<std::string>{"p", "q"}));
  EXPECT_EQ(t->Int(8, 0), 1);
}

TEST(Duck, ManyChunksAndPrepared) {
  auto con = Connection::Open("");
  ASSERT_TRUE(con.ok());
  ASSERT_TRUE(con->Execute("CREATE TABLE t(i BIGINT, s VARCHAR)").ok());
  auto ins = con->Prepare("INSERT INTO t VALUES ($1, $2)");
  ASSERT_TRUE(ins.ok());
  for (int i = 0; i < 5000; ++i) {
    ASSERT_TRUE(ins->BindInt(1, i).ok());
    ASSERT_TRUE(ins->BindString(2, "row " + std::to_string(i)).ok());
    ASSERT_TRUE(ins->Execute().ok());
  }
  auto t = con->Query("SELECT i, s FROM t ORDER BY i");
  ASSERT_TRUE(t.ok());
  ASSERT_EQ(t->rows(), 5000u);  // more than one 2048-row chunk
  EXPECT_EQ(t->Int(0, 4999), 4999);
  EXPECT_EQ(t->String(1, 3000), "row 3000");
}

TEST(Duck, ErrorsAreValues) {
  auto con = Connection::Open("");
  ASSERT_TRUE(con.ok());
  auto t = con->Query("SELECT * FROM read_parquet('/nonexistent/x.parquet')");
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("/nonexistent/x.parquet"), std::string::npos);
  auto u = con->Query("SELECT {'a': 1} AS st");
  ASSERT_FALSE(u.ok());
  EXPECT_NE(u.status().message().find("'st'"), std::string::npos);
}

TEST(Duck, ReadsFixedSizeListParquet) {
  DEMIAN_FIXTURE_OR_SKIP(root, "lerobot/rebot_devarm_v30");
  auto con = Connection::Open("");
  ASSERT_TRUE(con.ok());
  auto t = con->Query("SELECT \"observation.state\" AS s FROM read_parquet(" +
                      Quote(root + "/data/chunk-000/file-000.parquet") + ")");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  EXPECT_EQ(t->rows(), 871u);
  EXPECT_EQ(t->DoubleList(0, 0).second, 7u);
}

}  // namespace duck_test
}  // namespace
}  // namespace demian::sql
