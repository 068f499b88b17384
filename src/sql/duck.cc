#include "sql/duck.h"

#include <duckdb.h>

#include <cstring>
#include <functional>
#include <utility>

namespace demian::sql {

class Database {
 public:
  explicit Database(duckdb_database db) : db_(db) {}
  ~Database() { duckdb_close(&db_); }
  duckdb_database get() const { return db_; }

 private:
  duckdb_database db_;
};

namespace {

std::string TypeName(duckdb_logical_type t) {
  char* s = duckdb_logical_type_get_alias(t);
  if (s) {
    std::string r(s);
    duckdb_free(s);
    return r;
  }
  switch (duckdb_get_type_id(t)) {
    case DUCKDB_TYPE_BOOLEAN: return "BOOLEAN";
    case DUCKDB_TYPE_TINYINT: return "TINYINT";
    case DUCKDB_TYPE_SMALLINT: return "SMALLINT";
    case DUCKDB_TYPE_INTEGER: return "INTEGER";
    case DUCKDB_TYPE_BIGINT: return "BIGINT";
    case DUCKDB_TYPE_FLOAT: return "FLOAT";
    case DUCKDB_TYPE_DOUBLE: return "DOUBLE";
    case DUCKDB_TYPE_VARCHAR: return "VARCHAR";
    case DUCKDB_TYPE_LIST: return "LIST";
    case DUCKDB_TYPE_ARRAY: return "ARRAY";
    case DUCKDB_TYPE_STRUCT: return "STRUCT";
    case DUCKDB_TYPE_TIMESTAMP: return "TIMESTAMP";
    case DUCKDB_TYPE_BLOB: return "BLOB";
    case DUCKDB_TYPE_DECIMAL: return "DECIMAL";
    default: return "type#" + std::to_string(static_cast<int>(duckdb_get_type_id(t)));
  }
}

bool IsIntegerType(duckdb_type id) {
  switch (id) {
    case DUCKDB_TYPE_TINYINT: case DUCKDB_TYPE_SMALLINT: case DUCKDB_TYPE_INTEGER:
    case DUCKDB_TYPE_BIGINT: case DUCKDB_TYPE_UTINYINT: case DUCKDB_TYPE_USMALLINT:
    case DUCKDB_TYPE_UINTEGER: case DUCKDB_TYPE_UBIGINT: case DUCKDB_TYPE_HUGEINT:
      return true;
    default:
      return false;
  }
}

bool IsFloatType(duckdb_type id) { return id == DUCKDB_TYPE_FLOAT || id == DUCKDB_TYPE_DOUBLE; }

// Reads element `i` of a numeric vector as double.
double NumberAt(const void* data, duckdb_type id, idx_t i) {
  switch (id) {
    case DUCKDB_TYPE_TINYINT: return static_cast<const int8_t*>(data)[i];
    case DUCKDB_TYPE_SMALLINT: return static_cast<const int16_t*>(data)[i];
    case DUCKDB_TYPE_INTEGER: return static_cast<const int32_t*>(data)[i];
    case DUCKDB_TYPE_BIGINT: return static_cast<double>(static_cast<const int64_t*>(data)[i]);
    case DUCKDB_TYPE_UTINYINT: return static_cast<const uint8_t*>(data)[i];
    case DUCKDB_TYPE_USMALLINT: return static_cast<const uint16_t*>(data)[i];
    case DUCKDB_TYPE_UINTEGER: return static_cast<const uint32_t*>(data)[i];
    case DUCKDB_TYPE_UBIGINT: return static_cast<double>(static_cast<const uint64_t*>(data)[i]);
    case DUCKDB_TYPE_HUGEINT: {
      const duckdb_hugeint h = static_cast<const duckdb_hugeint*>(data)[i];
      return static_cast<double>(h.upper) * 18446744073709551616.0 + static_cast<double>(h.lower);
    }
    case DUCKDB_TYPE_FLOAT: return static_cast<const float*>(data)[i];
    case DUCKDB_TYPE_DOUBLE: return static_cast<const double*>(data)[i];
    case DUCKDB_TYPE_BOOLEAN: return static_cast<const bool*>(data)[i] ? 1.0 : 0.0;
    default: return 0.0;
  }
}

int64_t IntAt(const void* data, duckdb_type id, idx_t i) {
  switch (id) {
    case DUCKDB_TYPE_TINYINT: return static_cast<const int8_t*>(data)[i];
    case DUCKDB_TYPE_SMALLINT: return static_cast<const int16_t*>(data)[i];
    case DUCKDB_TYPE_INTEGER: return static_cast<const int32_t*>(data)[i];
    case DUCKDB_TYPE_BIGINT: return static_cast<const int64_t*>(data)[i];
    case DUCKDB_TYPE_UTINYINT: return static_cast<const uint8_t*>(data)[i];
    case DUCKDB_TYPE_USMALLINT: return static_cast<const uint16_t*>(data)[i];
    case DUCKDB_TYPE_UINTEGER: return static_cast<const uint32_t*>(data)[i];
    case DUCKDB_TYPE_UBIGINT: return static_cast<int64_t>(static_cast<const uint64_t*>(data)[i]);
    case DUCKDB_TYPE_HUGEINT: {
      // SUM() of BIGINT yields HUGEINT; values DeMiAn sums fit in 64 bits.
      const duckdb_hugeint h = static_cast<const duckdb_hugeint*>(data)[i];
      return static_cast<int64_t>(h.lower);
    }
    default: return 0;
  }
}

std::string StringAt(const void* data, idx_t i) {
  duckdb_string_t s = static_cast<const duckdb_string_t*>(data)[i];
  uint32_t len = duckdb_string_t_length(s);
  const char* p = duckdb_string_t_data(&s);
  // duckdb_string_t_data on an inlined copy points into our local `s`; copy now.
  return std::string(p, len);
}

// DuckDB reports a file held by another process as an IO error naming the lock; the C API has
// no finer type for it, so the text is read here, once, and nowhere else in the tree.
bool IsLockConflict(std::string_view message) {
  return message.find("Could not set lock") != std::string_view::npos ||
         message.find("Conflicting lock") != std::string_view::npos;
}

// The Status of a failed statement (see the table in duck.h).
Status StatementError(duckdb_result* res, const char* fallback) {
  const char* e = duckdb_result_error(res);
  std::string message = e ? e : fallback;
  switch (duckdb_result_error_type(res)) {
    case DUCKDB_ERROR_IO:
      if (IsLockConflict(message)) return Status::Locked(std::move(message));
      break;
    case DUCKDB_ERROR_PERMISSION:
    case DUCKDB_ERROR_OUT_OF_MEMORY:
      return Status::Io(std::move(message));
    case DUCKDB_ERROR_INTERRUPT:
      return Status::Unavailable(std::move(message));
    default:
      break;
  }
  return Status::Corrupt(std::move(message));
}

bool RowValid(uint64_t* validity, idx_t row) {
  return validity == nullptr || duckdb_validity_row_is_valid(validity, row);
}

struct ColumnReader {
  ColumnKind kind;
  duckdb_type elem_type = DUCKDB_TYPE_INVALID;  // for lists: the child type; else the type
  bool is_array = false;
  idx_t array_size = 0;
};

Result<ColumnReader> MakeReader(duckdb_logical_type t, const std::string& name) {
  ColumnReader r{};
  duckdb_type id = duckdb_get_type_id(t);
  if (IsIntegerType(id)) { r.kind = ColumnKind::kInt64; r.elem_type = id; return r; }
  if (IsFloatType(id)) { r.kind = ColumnKind::kDouble; r.elem_type = id; return r; }
  if (id == DUCKDB_TYPE_BOOLEAN) { r.kind = ColumnKind::kBool; r.elem_type = id; return r; }
  if (id == DUCKDB_TYPE_VARCHAR) { r.kind = ColumnKind::kString; r.elem_type = id; return r; }
  if (id == DUCKDB_TYPE_LIST || id == DUCKDB_TYPE_ARRAY) {
    duckdb_logical_type child = id == DUCKDB_TYPE_LIST ? duckdb_list_type_child_type(t)
                                                       : duckdb_array_type_child_type(t);
    duckdb_type cid = duckdb_get_type_id(child);
    duckdb_destroy_logical_type(&child);
    r.is_array = id == DUCKDB_TYPE_ARRAY;
    if (r.is_array) r.array_size = duckdb_array_type_array_size(t);
    r.elem_type = cid;
    if (IsIntegerType(cid) || IsFloatType(cid) || cid == DUCKDB_TYPE_BOOLEAN) {
      r.kind = ColumnKind::kDoubleList;
      return r;
    }
    if (cid == DUCKDB_TYPE_VARCHAR) { r.kind = ColumnKind::kStringList; return r; }
  }
  return Status::InvalidArgument("column '" + name + "' has type " + TypeName(t) +
                                 ", which DeMiAn reads only after a CAST in the query");
}

}  // namespace

int Table::Find(std::string_view name) const {
  for (size_t i = 0; i < cols_.size(); ++i)
    if (cols_[i].name == name) return static_cast<int>(i);
  return -1;
}

int64_t Table::Int(size_t col, size_t row) const {
  const Column& c = cols_[col];
  if (c.kind == ColumnKind::kDouble) return static_cast<int64_t>(c.doubles[row]);
  return c.ints[row];
}

double Table::Double(size_t col, size_t row) const {
  const Column& c = cols_[col];
  if (c.kind == ColumnKind::kDouble) return c.doubles[row];
  return static_cast<double>(c.ints[row]);
}

const std::string& Table::String(size_t col, size_t row) const { return cols_[col].strings[row]; }

std::pair<const double*, size_t> Table::DoubleList(size_t col, size_t row) const {
  const Column& c = cols_[col];
  uint64_t b = c.offsets[row], e = c.offsets[row + 1];
  return {c.doubles.data() + b, static_cast<size_t>(e - b)};
}

std::vector<std::string> Table::StringList(size_t col, size_t row) const {
  const Column& c = cols_[col];
  return std::vector<std::string>(c.strings.begin() + static_cast<long>(c.offsets[row]),
                                  c.strings.begin() + static_cast<long>(c.offsets[row + 1]));
}

// ---------------------------------------------------------------------------------------------

namespace {

// Builds Tables from the chunks of one result: the columns' readers are set up once from the
// result's schema, then each chunk's rows are appended; Take() hands the rows so far over as a
// Table and starts the next one empty (a streamed query's blocks).
class TableBuilder {
 public:
  static Result<TableBuilder> For(duckdb_result* res) {
    TableBuilder b;
    idx_t ncols = duckdb_column_count(res);
    b.cols_.resize(ncols);
    for (idx_t i = 0; i < ncols; ++i) {
      duckdb_logical_type t = duckdb_column_logical_type(res, i);
      b.cols_[i].name = duckdb_column_name(res, i);
      b.cols_[i].type_name = TypeName(t);
      auto reader = MakeReader(t, b.cols_[i].name);
      duckdb_destroy_logical_type(&t);
      if (!reader.ok()) return reader.status();
      b.cols_[i].kind = reader->kind;
      b.readers_.push_back(*reader);
    }
    b.Reset();
    return b;
  }

  // Reserves room for `expected_rows`, so a large result is not copied through a chain of
  // doubling reallocations: at the peak the process holds DuckDB's result and one exactly sized
  // copy, not DuckDB's result and up to three times it. List elements are reserved from the
  // first chunk's elements per row (exact for fixed-size state/action vectors; a longer tail
  // grows as usual).
  void Reserve(size_t expected_rows) {
    expected_rows_ = expected_rows;
    for (size_t c = 0; c < cols_.size(); ++c) {
      Column& col = cols_[c];
      col.valid.reserve(expected_rows);
      switch (readers_[c].kind) {
        case ColumnKind::kInt64:
        case ColumnKind::kBool:
          col.ints.reserve(expected_rows);
          break;
        case ColumnKind::kDouble:
          col.doubles.reserve(expected_rows);
          break;
        case ColumnKind::kString:
          col.strings.reserve(expected_rows);
          break;
        case ColumnKind::kDoubleList:
        case ColumnKind::kStringList:
          col.offsets.reserve(expected_rows + 1);
          break;
      }
    }
  }

  size_t rows() const { return rows_; }

  void Append(duckdb_data_chunk chunk) {
    idx_t n = duckdb_data_chunk_get_size(chunk);
    for (idx_t c = 0; c < cols_.size(); ++c) {
      duckdb_vector vec = duckdb_data_chunk_get_vector(chunk, c);
      void* data = duckdb_vector_get_data(vec);
      uint64_t* validity = duckdb_vector_get_validity(vec);
      Column& col = cols_[c];
      const ColumnReader& rd = readers_[c];
      if (rows_ == 0 && n > 0 && expected_rows_ > 0 &&
          (rd.kind == ColumnKind::kDoubleList || rd.kind == ColumnKind::kStringList)) {
        const double per_row = rd.is_array ? static_cast<double>(rd.array_size)
                                            : static_cast<double>(duckdb_list_vector_get_size(vec)) /
                                                  static_cast<double>(n);
        const auto elements = static_cast<size_t>(per_row * static_cast<double>(expected_rows_));
        if (rd.kind == ColumnKind::kDoubleList) col.doubles.reserve(elements);
        else col.strings.reserve(elements);
      }
      for (idx_t r = 0; r < n; ++r) {
        bool ok = RowValid(validity, r);
        col.valid.push_back(ok ? 1 : 0);
        switch (rd.kind) {
          case ColumnKind::kInt64:
            col.ints.push_back(ok ? IntAt(data, rd.elem_type, r) : 0);
            break;
          case ColumnKind::kBool:
            col.ints.push_back(ok && static_cast<const bool*>(data)[r] ? 1 : 0);
            break;
          case ColumnKind::kDouble:
            col.doubles.push_back(ok ? NumberAt(data, rd.elem_type, r) : 0.0);
            break;
          case ColumnKind::kString:
            col.strings.push_back(ok ? StringAt(data, r) : std::string());
            break;
          case ColumnKind::kDoubleList:
          case ColumnKind::kStringList: {
            idx_t begin = 0, len = 0;
            duckdb_vector child;
            if (rd.is_array) {
              child = duckdb_array_vector_get_child(vec);
              begin = r * rd.array_size;
              len = ok ? rd.array_size : 0;
            } else {
              child = duckdb_list_vector_get_child(vec);
              if (ok) {
                auto* entries = static_cast<duckdb_list_entry*>(data);
                begin = entries[r].offset;
                len = entries[r].length;
              }
            }
            void* cdata = duckdb_vector_get_data(child);
            uint64_t* cvalid = duckdb_vector_get_validity(child);
            for (idx_t k = 0; k < len; ++k) {
              bool eok = RowValid(cvalid, begin + k);
              if (rd.kind == ColumnKind::kDoubleList)
                col.doubles.push_back(eok ? NumberAt(cdata, rd.elem_type, begin + k) : 0.0);
              else
                col.strings.push_back(eok ? StringAt(cdata, begin + k) : std::string());
            }
            size_t total = rd.kind == ColumnKind::kDoubleList ? col.doubles.size() : col.strings.size();
            col.offsets.push_back(total);
            break;
          }
        }
      }
    }
    rows_ += n;
  }

  Table Take() {
    std::vector<Column> next(cols_.size());
    for (size_t c = 0; c < cols_.size(); ++c) {
      next[c].name = cols_[c].name;
      next[c].kind = cols_[c].kind;
      next[c].type_name = cols_[c].type_name;
    }
    Table t(rows_, std::move(cols_));
    cols_ = std::move(next);
    Reset();
    return t;
  }

 private:
  void Reset() {
    rows_ = 0;
    expected_rows_ = 0;
    for (size_t c = 0; c < cols_.size(); ++c)
      if (cols_[c].kind == ColumnKind::kDoubleList || cols_[c].kind == ColumnKind::kStringList)
        cols_[c].offsets.push_back(0);
  }

  std::vector<Column> cols_;
  std::vector<ColumnReader> readers_;
  size_t rows_ = 0;
  size_t expected_rows_ = 0;
};

Result<Table> Materialise(duckdb_result* res) {
  DEMIAN_ASSIGN_OR_RETURN(auto builder, TableBuilder::For(res));
  builder.Reserve(static_cast<size_t>(duckdb_row_count(res)));  // a materialised result knows it
  while (duckdb_data_chunk chunk = duckdb_fetch_chunk(*res)) {
    builder.Append(chunk);
    duckdb_destroy_data_chunk(&chunk);
  }
  return builder.Take();
}

}  // namespace

Result<Connection> Connection::Open(const std::string& path, int threads) {
  duckdb_database db;
  char* err = nullptr;
  duckdb_config config;
  if (duckdb_create_config(&config) == DuckDBError) return Status::Internal("duckdb_create_config failed");
  // Keep DuckDB from phoning home or auto-installing extensions: the machine is offline.
  duckdb_set_config(config, "autoinstall_known_extensions", "false");
  duckdb_set_config(config, "autoload_known_extensions", "true");
  const std::string thread_count = std::to_string(threads);
  if (threads > 0) duckdb_set_config(config, "threads", thread_count.c_str());
  const char* p = path.empty() ? nullptr : path.c_str();
  duckdb_state st = duckdb_open_ext(p, &db, config, &err);
  duckdb_destroy_config(&config);
  if (st == DuckDBError) {
    std::string msg = err ? err : "unknown error";
    if (err) duckdb_free(err);
    std::string what = "cannot open DuckDB database '" + path + "': " + msg;
    return IsLockConflict(msg) ? Status::Locked(std::move(what)) : Status::Io(std::move(what));
  }
  Connection c;
  c.db_ = std::make_shared<Database>(db);
  duckdb_connection con;
  if (duckdb_connect(db, &con) == DuckDBError)
    return Status::Io("cannot connect to DuckDB database '" + path + "'");
  c.con_ = con;
  return c;
}

Result<Connection> Connection::Another() const {
  Connection c;
  c.db_ = db_;
  duckdb_connection con;
  if (duckdb_connect(db_->get(), &con) == DuckDBError)
    return Status::Io("cannot open a second DuckDB connection");
  c.con_ = con;
  return c;
}

Connection::~Connection() {
  if (con_) {
    auto con = static_cast<duckdb_connection>(con_);
    duckdb_disconnect(&con);
  }
}

Connection::Connection(Connection&& o) noexcept : db_(std::move(o.db_)), con_(o.con_) { o.con_ = nullptr; }

Connection& Connection::operator=(Connection&& o) noexcept {
  if (this != &o) {
    if (con_) {
      auto con = static_cast<duckdb_connection>(con_);
      duckdb_disconnect(&con);
    }
    db_ = std::move(o.db_);
    con_ = o.con_;
    o.con_ = nullptr;
  }
  return *this;
}

Status Connection::Execute(const std::string& sql) {
  duckdb_result res;
  duckdb_state st = duckdb_query(static_cast<duckdb_connection>(con_), sql.c_str(), &res);
  Status s;
  if (st == DuckDBError) s = StatementError(&res, "query failed");
  duckdb_destroy_result(&res);
  return s;
}

Result<Table> Connection::Query(const std::string& sql) {
  duckdb_result res;
  duckdb_state st = duckdb_query(static_cast<duckdb_connection>(con_), sql.c_str(), &res);
  if (st == DuckDBError) {
    Status s = StatementError(&res, "query failed");
    duckdb_destroy_result(&res);
    return s;
  }
  auto t = Materialise(&res);
  duckdb_destroy_result(&res);
  return t;
}

Status Connection::QueryBlocks(const std::string& sql, size_t block_rows,
                               const std::function<Status(const Table&)>& each) {
  if (block_rows == 0) block_rows = 1;
  duckdb_prepared_statement stmt;
  if (duckdb_prepare(static_cast<duckdb_connection>(con_), sql.c_str(), &stmt) == DuckDBError) {
    // A prepare error carries no error type; running the statement fails the same way (binding
    // is where it failed) and classifies it as Query would (a lock, a missing file, bad data).
    duckdb_destroy_prepare(&stmt);
    duckdb_result res;
    Status s = duckdb_query(static_cast<duckdb_connection>(con_), sql.c_str(), &res) == DuckDBError
                   ? StatementError(&res, "query failed")
                   : Status::Internal("a query that failed to prepare ran: " + sql);
    duckdb_destroy_result(&res);
    return s;
  }
  duckdb_pending_result pending;
  if (duckdb_pending_prepared_streaming(stmt, &pending) == DuckDBError) {
    Status s = Status::Corrupt(duckdb_pending_error(pending) ? duckdb_pending_error(pending) : "query failed");
    duckdb_destroy_pending(&pending);
    duckdb_destroy_prepare(&stmt);
    return s;
  }
  duckdb_result res;
  duckdb_state st = duckdb_execute_pending(pending, &res);
  duckdb_destroy_pending(&pending);
  duckdb_destroy_prepare(&stmt);
  if (st == DuckDBError) {
    Status s = StatementError(&res, "query failed");
    duckdb_destroy_result(&res);
    return s;
  }
  Status s;
  auto builder = TableBuilder::For(&res);
  if (!builder.ok()) s = builder.status();
  while (s.ok()) {
    duckdb_data_chunk chunk = duckdb_fetch_chunk(res);
    if (!chunk) {
      // A streamed query that fails mid-way (a corrupt file past the first rows) ends its chunks
      // early and leaves the error on the result.
      if (const char* e = duckdb_result_error(&res); e != nullptr && *e != '\0')
        s = StatementError(&res, "query failed");
      else if (builder->rows() > 0)
        s = each(builder->Take());
      break;
    }
    builder->Append(chunk);
    duckdb_destroy_data_chunk(&chunk);
    if (builder->rows() >= block_rows) s = each(builder->Take());
  }
  duckdb_destroy_result(&res);
  return s;
}

Result<Prepared> Connection::Prepare(const std::string& sql) {
  duckdb_prepared_statement stmt;
  if (duckdb_prepare(static_cast<duckdb_connection>(con_), sql.c_str(), &stmt) == DuckDBError) {
    std::string e = duckdb_prepare_error(stmt) ? duckdb_prepare_error(stmt) : "prepare failed";
    duckdb_destroy_prepare(&stmt);
    return Status::InvalidArgument(e);
  }
  Prepared p;
  p.stmt_ = stmt;
  p.sql_ = sql;
  return p;
}

Result<Appender> Connection::QueryAppender(const std::string& sql, const std::vector<AppendType>& types) {
  std::vector<duckdb_logical_type> logical;
  logical.reserve(types.size());
  for (AppendType t : types) {
    duckdb_type id = DUCKDB_TYPE_VARCHAR;
    switch (t) {
      case AppendType::kVarchar: id = DUCKDB_TYPE_VARCHAR; break;
      case AppendType::kBigint: id = DUCKDB_TYPE_BIGINT; break;
      case AppendType::kInteger: id = DUCKDB_TYPE_INTEGER; break;
      case AppendType::kDouble: id = DUCKDB_TYPE_DOUBLE; break;
    }
    logical.push_back(duckdb_create_logical_type(id));
  }
  duckdb_appender app = nullptr;
  duckdb_state st = duckdb_appender_create_query(static_cast<duckdb_connection>(con_), sql.c_str(), logical.size(),
                                                 logical.data(), nullptr, nullptr, &app);
  for (auto& t : logical) duckdb_destroy_logical_type(&t);
  if (st == DuckDBError) {
    std::string e = "cannot create an appender";
    if (app) {
      duckdb_error_data err = duckdb_appender_error_data(app);
      if (err && duckdb_error_data_has_error(err)) e += std::string(": ") + duckdb_error_data_message(err);
      if (err) duckdb_destroy_error_data(&err);
      duckdb_appender_destroy(&app);
    }
    return Status::InvalidArgument(e + " for: " + sql);
  }
  Appender a;
  a.app_ = app;
  return a;
}

// ---------------------------------------------------------------------------------------------

Appender::~Appender() {
  if (app_) {
    auto a = static_cast<duckdb_appender>(app_);
    duckdb_appender_destroy(&a);  // flushes rows still buffered (see duck.h)
  }
}
Appender::Appender(Appender&& o) noexcept : app_(o.app_) { o.app_ = nullptr; }
Appender& Appender::operator=(Appender&& o) noexcept {
  if (this != &o) {
    if (app_) {
      auto a = static_cast<duckdb_appender>(app_);
      duckdb_appender_destroy(&a);
    }
    app_ = o.app_;
    o.app_ = nullptr;
  }
  return *this;
}

Status Appender::Check(int state, const char* what) {
  if (state != DuckDBError) return Status::Ok();
  std::string e = std::string("appender: ") + what;
  duckdb_error_data err = duckdb_appender_error_data(static_cast<duckdb_appender>(app_));
  if (err && duckdb_error_data_has_error(err)) e += std::string(": ") + duckdb_error_data_message(err);
  if (err) duckdb_destroy_error_data(&err);
  return Status::Corrupt(e);
}

Status Appender::AppendString(std::string_view v) {
  return Check(duckdb_append_varchar_length(static_cast<duckdb_appender>(app_), v.data(), v.size()), "append");
}
Status Appender::AppendInt(int64_t v) {
  return Check(duckdb_append_int64(static_cast<duckdb_appender>(app_), v), "append");
}
Status Appender::AppendDouble(double v) {
  return Check(duckdb_append_double(static_cast<duckdb_appender>(app_), v), "append");
}
Status Appender::AppendNull() { return Check(duckdb_append_null(static_cast<duckdb_appender>(app_)), "append"); }
Status Appender::EndRow() { return Check(duckdb_appender_end_row(static_cast<duckdb_appender>(app_)), "end row"); }
Status Appender::Flush() { return Check(duckdb_appender_flush(static_cast<duckdb_appender>(app_)), "flush"); }

// ---------------------------------------------------------------------------------------------

Prepared::~Prepared() {
  if (stmt_) {
    auto s = static_cast<duckdb_prepared_statement>(stmt_);
    duckdb_destroy_prepare(&s);
  }
}
Prepared::Prepared(Prepared&& o) noexcept : stmt_(o.stmt_), sql_(std::move(o.sql_)) { o.stmt_ = nullptr; }
Prepared& Prepared::operator=(Prepared&& o) noexcept {
  if (this != &o) {
    if (stmt_) {
      auto s = static_cast<duckdb_prepared_statement>(stmt_);
      duckdb_destroy_prepare(&s);
    }
    stmt_ = o.stmt_;
    sql_ = std::move(o.sql_);
    o.stmt_ = nullptr;
  }
  return *this;
}

namespace {
Status BindResult(duckdb_state st, int index) {
  if (st == DuckDBError) return Status::InvalidArgument("cannot bind parameter " + std::to_string(index));
  return Status::Ok();
}
}  // namespace

Status Prepared::BindString(int i, std::string_view v) {
  return BindResult(duckdb_bind_varchar_length(static_cast<duckdb_prepared_statement>(stmt_), i,
                                               v.data(), v.size()), i);
}
Status Prepared::BindInt(int i, int64_t v) {
  return BindResult(duckdb_bind_int64(static_cast<duckdb_prepared_statement>(stmt_), i, v), i);
}
Status Prepared::BindDouble(int i, double v) {
  return BindResult(duckdb_bind_double(static_cast<duckdb_prepared_statement>(stmt_), i, v), i);
}
Status Prepared::BindBool(int i, bool v) {
  return BindResult(duckdb_bind_boolean(static_cast<duckdb_prepared_statement>(stmt_), i, v), i);
}
Status Prepared::BindNull(int i) {
  return BindResult(duckdb_bind_null(static_cast<duckdb_prepared_statement>(stmt_), i), i);
}
Status Prepared::BindBlob(int i, const void* data, size_t size) {
  return BindResult(duckdb_bind_blob(static_cast<duckdb_prepared_statement>(stmt_), i, data, size), i);
}

Status Prepared::Execute() {
  duckdb_result res;
  duckdb_state st = duckdb_execute_prepared(static_cast<duckdb_prepared_statement>(stmt_), &res);
  Status s;
  if (st == DuckDBError) s = StatementError(&res, "statement failed");
  duckdb_destroy_result(&res);
  return s;
}

Result<Table> Prepared::ExecuteQuery() {
  duckdb_result res;
  duckdb_state st = duckdb_execute_prepared(static_cast<duckdb_prepared_statement>(stmt_), &res);
  if (st == DuckDBError) {
    Status s = StatementError(&res, "statement failed");
    duckdb_destroy_result(&res);
    return s;
  }
  auto t = Materialise(&res);
  duckdb_destroy_result(&res);
  return t;
}

std::string Quote(std::string_view text) {
  std::string r = "'";
  for (char c : text) {
    if (c == '\'') r += '\'';
    r += c;
  }
  return r + "'";
}

std::string QuoteIdent(std::string_view name) {
  std::string r = "\"";
  for (char c : name) {
    if (c == '"') r += '"';
    r += c;
  }
  return r + "\"";
}

}  // namespace demian::sql
