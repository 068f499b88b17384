// duck.h — a small RAII layer over DuckDB's C API (duckdb.h, DuckDB 1.4.4).
//
// DeMiAn reads Parquet and JSON, keeps its annotation store and writes its exports through
// DuckDB. This header is the only place that includes duckdb.h; everything else uses these
// types, which return Status/Result instead of DuckDB error codes.
//
// Ownership: Database owns the duckdb_database; Connection owns one duckdb_connection and keeps
// its Database alive (shared_ptr). Table is a fully materialised query result (owned values,
// no pointers into DuckDB memory), so it outlives the connection.
//
// Thread-safety: a Database may be shared by threads, each with its own Connection. A
// Connection, and a Prepared statement, must be used by one thread at a time.
//
// Errors: DuckDB failures become these codes (the message is DuckDB's, prefixed as noted):
//   opening a file another process holds ("Could not set lock"), or ATTACHing one  kLocked
//   opening a file that cannot be opened otherwise                                kIo
//   a statement failing on I/O permissions or memory                              kIo
//   a statement interrupted                                                       kUnavailable
//   a statement that cannot be prepared (bad SQL), a parameter that cannot be bound kInvalidArgument
//   any other failing statement (bad data, a missing table or file, constraint)   kCorrupt
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace demian::sql {

// Logical kind of a materialised column. Integer types of every width (HUGEINT, as SUM()
// returns, read modulo 2^64) become kInt64,
// FLOAT/DOUBLE/DECIMAL become kDouble, LIST/ARRAY of numbers become kDoubleList,
// LIST of VARCHAR becomes kStringList. Anything else (STRUCT, TIMESTAMP, ...) must be
// cast in the SQL; Query reports the column name and type otherwise.
enum class ColumnKind { kInt64, kDouble, kBool, kString, kDoubleList, kStringList };

struct Column {
  std::string name;
  ColumnKind kind = ColumnKind::kInt64;
  std::string type_name;          // DuckDB's spelling, e.g. "FLOAT[7]", for messages
  std::vector<uint8_t> valid;     // 1 = value present, 0 = NULL; one per row
  std::vector<int64_t> ints;      // kInt64, kBool (0/1)
  std::vector<double> doubles;    // kDouble; kDoubleList: flattened elements
  std::vector<std::string> strings;  // kString; kStringList: flattened elements
  std::vector<uint64_t> offsets;  // lists: row r spans [offsets[r], offsets[r+1])
};

class Table {
 public:
  Table() = default;
  Table(size_t rows, std::vector<Column> cols) : rows_(rows), cols_(std::move(cols)) {}
  size_t rows() const { return rows_; }
  size_t columns() const { return cols_.size(); }
  const Column& column(size_t i) const { return cols_[i]; }
  // Index of the column named `name`, or -1.
  int Find(std::string_view name) const;

  bool IsNull(size_t col, size_t row) const { return !cols_[col].valid[row]; }
  int64_t Int(size_t col, size_t row) const;        // kInt64/kBool; kDouble truncated
  double Double(size_t col, size_t row) const;      // kDouble/kInt64/kBool
  const std::string& String(size_t col, size_t row) const;  // kString only
  // Elements of a list cell (kDoubleList): [begin, end) into column(col).doubles.
  std::pair<const double*, size_t> DoubleList(size_t col, size_t row) const;
  std::vector<std::string> StringList(size_t col, size_t row) const;

 private:
  size_t rows_ = 0;
  std::vector<Column> cols_;
};

class Database;

// A prepared statement with positional parameters ($1, $2, ... or ?), 1-based in Bind*.
class Prepared {
 public:
  ~Prepared();
  Prepared(const Prepared&) = delete;
  Prepared& operator=(const Prepared&) = delete;
  Prepared(Prepared&& other) noexcept;
  Prepared& operator=(Prepared&& other) noexcept;

  Status BindString(int index, std::string_view value);
  Status BindInt(int index, int64_t value);
  Status BindDouble(int index, double value);
  Status BindBool(int index, bool value);
  Status BindNull(int index);
  Status BindBlob(int index, const void* data, size_t size);
  // Runs the statement with the current bindings; bindings stay set for the next call.
  Status Execute();
  Result<Table> ExecuteQuery();

 private:
  friend class Connection;
  Prepared() = default;
  void* stmt_ = nullptr;  // duckdb_prepared_statement
  std::string sql_;
};

class Connection;

// The logical type of one appended column.
enum class AppendType { kVarchar, kBigint, kInteger, kDouble };

// Rows buffered in memory and handed to one SQL statement per Flush (DuckDB's query appender):
// the statement reads them as the table `appended_data` with columns col1, col2, ... So
// "INSERT OR REPLACE INTO t SELECT * FROM appended_data" is a set-based upsert of a whole batch.
// Append values column by column, EndRow after each row, Flush to run the statement on every
// row since the last Flush (inside the connection's open transaction, or as its own).
// Destroying an Appender flushes rows still buffered (DuckDB has no way to discard them), so a
// caller that gives up on a batch flushes it inside a transaction it then rolls back.
// Owned by the caller; must not outlive its Connection; one thread at a time.
class Appender {
 public:
  ~Appender();
  Appender(const Appender&) = delete;
  Appender& operator=(const Appender&) = delete;
  Appender(Appender&& other) noexcept;
  Appender& operator=(Appender&& other) noexcept;

  Status AppendString(std::string_view value);
  Status AppendInt(int64_t value);  // kBigint or kInteger columns
  Status AppendDouble(double value);
  Status AppendNull();
  Status EndRow();
  // Runs the statement over the buffered rows; afterwards the buffer is empty. On error the
  // appender is unusable (make a new one).
  Status Flush();

 private:
  friend class Connection;
  Appender() = default;
  Status Check(int state, const char* what);
  void* app_ = nullptr;  // duckdb_appender
};

class Connection {
 public:
  // Opens (creating if needed) the database file at `path`; ":memory:" or "" for in-memory.
  // `threads` > 0 sets DuckDB's worker threads at open (a later SET threads first starts the
  // default pool, one per core, and then stops it: ~3 ms per database); 0 keeps DuckDB's default.
  static Result<Connection> Open(const std::string& path, int threads = 0);

  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  Connection(Connection&& other) noexcept;
  Connection& operator=(Connection&& other) noexcept;

  // A second connection to the same database (for another thread).
  Result<Connection> Another() const;

  // Runs one or more statements, discarding results.
  Status Execute(const std::string& sql);
  // Runs a query and materialises its result.
  Result<Table> Query(const std::string& sql);
  // Runs a query as a stream and hands its rows to `each` in blocks of about `block_rows` rows
  // (a block ends at the first DuckDB chunk, of up to 2,048 rows, that reaches it; the last block
  // may be shorter; a result with no rows calls `each` never). Stops at the first error, `each`'s
  // included, and returns it. Memory: one block and DuckDB's streaming state, not the result: a
  // query without ORDER BY or aggregates over a large input stays small.
  Status QueryBlocks(const std::string& sql, size_t block_rows, const std::function<Status(const Table&)>& each);
  Result<Prepared> Prepare(const std::string& sql);
  // A query appender (see Appender) for `sql` over columns of `types`.
  Result<Appender> QueryAppender(const std::string& sql, const std::vector<AppendType>& types);

 private:
  Connection() = default;
  std::shared_ptr<Database> db_;
  void* con_ = nullptr;  // duckdb_connection
};

// 'text' with single quotes doubled, for building SQL with file paths and literals.
std::string Quote(std::string_view text);
// "name" with double quotes doubled, for identifiers such as "observation.state".
std::string QuoteIdent(std::string_view name);

}  // namespace demian::sql
