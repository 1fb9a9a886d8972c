// Status and Result<T>: how runtime failures travel in cvbar.
//
// Bugs (broken invariants) abort through CVBAR_CHECK. Everything that can go
// wrong at run time -- a bad file, an unplugged camera, a garbage packet --
// comes back as a Status or a Result<T> carrying a code and a one-line
// message that names the problem and the file or field. No exception crosses
// a thread, an Asio handler or a process boundary.
//
// The codes follow absl::StatusCode numerically so that they map 1:1 onto the
// wire protocol's cvbar.v1.ErrorCode.
//
//   Result<Volume> r = LoadVolume(path);
//   if (!r.ok()) { std::cerr << r.status().ToString() << "\n"; return 1; }
//   Volume v = std::move(r).value();
#pragma once

#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace cvbar {

enum class StatusCode : int {
  kOk = 0,
  kCancelled = 1,
  kUnknown = 2,
  kInvalidArgument = 3,
  kDeadlineExceeded = 4,
  kNotFound = 5,
  kAlreadyExists = 6,
  kPermissionDenied = 7,
  kResourceExhausted = 8,
  kFailedPrecondition = 9,
  kAborted = 10,
  kOutOfRange = 11,
  kUnimplemented = 12,
  kInternal = 13,
  kUnavailable = 14,
  kDataLoss = 15,
  kUnauthenticated = 16,
};

// Name of a code as in absl ("INVALID_ARGUMENT").
const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "INVALID_ARGUMENT: config.yaml: markers[1].hue_min: must be in [0, 180)"
  std::string ToString() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status OkStatus() { return Status(); }
inline Status InvalidArgument(std::string m) {
  return Status(StatusCode::kInvalidArgument, std::move(m));
}
inline Status NotFound(std::string m) { return Status(StatusCode::kNotFound, std::move(m)); }
inline Status Unavailable(std::string m) { return Status(StatusCode::kUnavailable, std::move(m)); }
inline Status Internal(std::string m) { return Status(StatusCode::kInternal, std::move(m)); }
inline Status DataLoss(std::string m) { return Status(StatusCode::kDataLoss, std::move(m)); }
inline Status FailedPrecondition(std::string m) {
  return Status(StatusCode::kFailedPrecondition, std::move(m));
}
inline Status OutOfRange(std::string m) { return Status(StatusCode::kOutOfRange, std::move(m)); }
inline Status Unimplemented(std::string m) {
  return Status(StatusCode::kUnimplemented, std::move(m));
}
inline Status ResourceExhausted(std::string m) {
  return Status(StatusCode::kResourceExhausted, std::move(m));
}

// A value or the Status saying why there is none. Constructing a Result from
// an OK Status is a bug.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}        // NOLINT(runtime/explicit)
  Result(Status status) : v_(std::move(status)) {  // NOLINT(runtime/explicit)
    if (std::get<Status>(v_).ok()) {
      std::fprintf(stderr, "cvbar: Result constructed from an OK status\n");
      std::abort();
    }
  }

  bool ok() const { return std::holds_alternative<T>(v_); }
  const Status& status() const {
    static const Status kOk;
    return ok() ? kOk : std::get<Status>(v_);
  }
  T& value() & { return Checked(); }
  const T& value() const& { return const_cast<Result*>(this)->Checked(); }
  T&& value() && { return std::move(Checked()); }
  T* operator->() { return &Checked(); }
  const T* operator->() const { return &const_cast<Result*>(this)->Checked(); }
  T& operator*() & { return Checked(); }
  const T& operator*() const& { return const_cast<Result*>(this)->Checked(); }

 private:
  T& Checked() {
    if (!ok()) {
      std::fprintf(stderr, "cvbar: value() on error result: %s\n",
                   std::get<Status>(v_).ToString().c_str());
      std::abort();
    }
    return std::get<T>(v_);
  }
  std::variant<T, Status> v_;
};

}  // namespace cvbar

// Propagates a non-OK Status from an expression returning Status.
#define CVBAR_RETURN_IF_ERROR(expr)        \
  do {                                     \
    ::cvbar::Status _cvbar_st = (expr);    \
    if (!_cvbar_st.ok()) return _cvbar_st; \
  } while (0)

#define CVBAR_CONCAT_INNER(a, b) a##b
#define CVBAR_CONCAT(a, b) CVBAR_CONCAT_INNER(a, b)
// CVBAR_ASSIGN_OR_RETURN(auto v, MakeV()); returns the Status on failure.
#define CVBAR_ASSIGN_OR_RETURN(lhs, expr)                                                         \
  auto CVBAR_CONCAT(_cvbar_r_, __LINE__) = (expr);                                                \
  if (!CVBAR_CONCAT(_cvbar_r_, __LINE__).ok()) return CVBAR_CONCAT(_cvbar_r_, __LINE__).status(); \
  lhs = std::move(CVBAR_CONCAT(_cvbar_r_, __LINE__)).value()

// Invariant check: a failure is a bug, so it aborts with file and line.
#define CVBAR_CHECK(cond)                                                           \
  do {                                                                              \
    if (!(cond)) {                                                                  \
      std::fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
      std::abort();                                                                 \
    }                                                                               \
  } while (0)
