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

// QueryBlocks hands every row over once, in order, in blocks of about the size asked for (whole
// DuckDB chunks: the first block to reach it ends there), and the same columns as Query.
TEST(Duck, QueryBlocksStreamsEveryRowInBlocks) {
  auto con = Connection::Open("");
  ASSERT_TRUE(con.ok());
  std::vector<size_t> sizes;
  int64_t next = 0;
  bool lists_ok = true;
  Status s = con->QueryBlocks("SELECT i, 'row ' || i AS s, [i, i + 1] AS l FROM range(10000) t(i)", 4096,
                              [&](const Table& t) {
                                sizes.push_back(t.rows());
                                for (size_t r = 0; r < t.rows(); ++r, ++next) {
                                  if (t.Int(0, r) != next || t.String(1, r) != "row " + std::to_string(next))
                                    return Status::Corrupt("row " + std::to_string(next) + " out of order");
                                  auto [p, n] = t.DoubleList(2, r);
                                  lists_ok = lists_ok && n == 2 && p[1] == static_cast<double>(next + 1);
                                }
                                return Status::Ok();
                              });
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(next, 10000);
  EXPECT_TRUE(lists_ok);
  ASSERT_GE(sizes.size(), 2u);
  for (size_t i = 0; i + 1 < sizes.size(); ++i) EXPECT_GE(sizes[i], 4096u);
  for (size_t n : sizes) EXPECT_LE(n, 4096u + 2048u);

  int calls = 0;
  Status none = con->QueryBlocks("SELECT 1 WHERE false", 10, [&](const Table&) {
    ++calls;
    return Status::Ok();
  });
  EXPECT_TRUE(none.ok());
  EXPECT_EQ(calls, 0);
}

// The first error ends the stream and is returned: the callback's own, a query that does not
// bind (classified as Query classifies it), and a file that turns out corrupt past the first rows.
TEST(Duck, QueryBlocksStopsAtTheFirstError) {
  auto con = Connection::Open("");
  ASSERT_TRUE(con.ok());
  int calls = 0;
  Status stop = con->QueryBlocks("SELECT * FROM range(100000)", 2048, [&](const Table&) {
    return ++calls == 2 ? Status::InvalidArgument("enough") : Status::Ok();
  });
  EXPECT_EQ(stop.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(calls, 2);

  Status missing = con->QueryBlocks("SELECT * FROM read_parquet('/nonexistent/x.parquet')", 10,
                                    [](const Table&) { return Status::Ok(); });
  auto query = con->Query("SELECT * FROM read_parquet('/nonexistent/x.parquet')");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.code(), query.status().code());
  EXPECT_NE(missing.message().find("/nonexistent/x.parquet"), std::string::npos);

  demian::testing::TempDir tmp("duck-blocks");
  const std::string good = (tmp.path() / "a.parquet").string(), bad = (tmp.path() / "b.parquet").string();
  ASSERT_TRUE(con->Execute("COPY (SELECT * FROM range(5000) t(i)) TO " + Quote(good) + " (FORMAT parquet)").ok());
  ASSERT_TRUE(con->Execute("COPY (SELECT * FROM range(5000) t(i)) TO " + Quote(bad) + " (FORMAT parquet)").ok());
  std::string bytes = demian::testing::ReadFile(bad);
  for (size_t i = 4; i + 8 < bytes.size() / 2; ++i) bytes[i] = '\x5a';  // the data pages, not the footer
  demian::testing::WriteFile(bad, bytes);
  int64_t rows = 0;
  Status corrupt = con->QueryBlocks("SELECT * FROM read_parquet([" + Quote(good) + ", " + Quote(bad) + "])", 1024,
                                    [&](const Table& t) {
                                      rows += static_cast<int64_t>(t.rows());
                                      return Status::Ok();
                                    });
  EXPECT_FALSE(corrupt.ok());
  EXPECT_LT(rows, 10000);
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
