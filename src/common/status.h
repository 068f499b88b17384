// status.h — errors as values at every library boundary.
//
// A Status is either OK or carries a code and a one-line message that names the file or the
// request that failed and, where possible, what to do about it. Result<T> is a T or a Status.
// Library functions return these instead of throwing; the CLI maps them to exit codes (see
// ExitCodeFor) and the proxy maps them to the peer protocol's error form.
//
// Thread-safety: values; safe to copy and move between threads.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace demian {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,   // the caller (user flag, config) asked for something malformed -> exit 2
  kNotFound,          // a file, key, episode or camera that does not exist
  kCorrupt,           // input bytes that do not parse (bad JSON, truncated mp4, bad parquet)
  kIo,                // the operating system refused (permissions, disk full)
  kUnavailable,       // a remote peer is down, timed out or refused; may succeed on retry
  kLocked,            // another process holds the file (a DuckDB store being written); may
                      // succeed once that process ends
  kInternal,          // a bug in DeMiAn; the message says where
};

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }
  static Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
  static Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
  static Status Corrupt(std::string m) { return {StatusCode::kCorrupt, std::move(m)}; }
  static Status Io(std::string m) { return {StatusCode::kIo, std::move(m)}; }
  static Status Unavailable(std::string m) { return {StatusCode::kUnavailable, std::move(m)}; }
  static Status Locked(std::string m) { return {StatusCode::kLocked, std::move(m)}; }
  static Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }

  // "not found: meta/info.json: ..." style text for logs and the CLI.
  std::string ToString() const;

  // Returns a copy whose message is prefixed with `context + ": "`.
  Status WithContext(const std::string& context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

// Exit code the CLI uses for a status: 0 ok, 2 invalid argument, 1 everything else.
int ExitCodeFor(const Status& s);

template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}                        // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {                 // NOLINT: implicit by design
    if (status_.ok()) status_ = Status::Internal("Result constructed from an OK status without a value");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }

  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }
  T& operator*() & { return *value_; }
  const T& operator*() const& { return *value_; }

 private:
  std::optional<T> value_;
  Status status_;  // OK iff value_ is set
};

}  // namespace demian

// Propagates a non-OK Status from an expression returning Status.
#define DEMIAN_RETURN_IF_ERROR(expr)              \
  do {                                            \
    ::demian::Status demian_status_ = (expr);     \
    if (!demian_status_.ok()) return demian_status_; \
  } while (0)

#define DEMIAN_CONCAT_INNER_(a, b) a##b
#define DEMIAN_CONCAT_(a, b) DEMIAN_CONCAT_INNER_(a, b)
// DEMIAN_ASSIGN_OR_RETURN(auto x, ExprReturningResult());
#define DEMIAN_ASSIGN_OR_RETURN(lhs, expr) \
  DEMIAN_ASSIGN_OR_RETURN_IMPL_(DEMIAN_CONCAT_(demian_result_, __LINE__), lhs, expr)
#define DEMIAN_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                  \
  if (!tmp.ok()) return tmp.status();                 \
  lhs = std::move(tmp).value()
