// Status propagation helpers for absl::Status / absl::StatusOr.
//
//   RTDIFF_RETURN_IF_ERROR(expr);        returns expr's status if it is not OK.
//   RTDIFF_ASSIGN_OR_RETURN(lhs, expr);  assigns expr's value to lhs, or returns its status.
#ifndef RTDIFF_COMMON_BASE_STATUS_MACROS_H_
#define RTDIFF_COMMON_BASE_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define RTDIFF_STATUS_CONCAT_INNER_(a, b) a##b
#define RTDIFF_STATUS_CONCAT_(a, b) RTDIFF_STATUS_CONCAT_INNER_(a, b)

#define RTDIFF_RETURN_IF_ERROR(expr)                 \
  do {                                               \
    ::absl::Status rtdiff_status_ = (expr);          \
    if (!rtdiff_status_.ok()) return rtdiff_status_; \
  } while (0)

#define RTDIFF_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                  \
  if (!tmp.ok()) return std::move(tmp).status();      \
  lhs = std::move(tmp).value()

#define RTDIFF_ASSIGN_OR_RETURN(lhs, expr) \
  RTDIFF_ASSIGN_OR_RETURN_IMPL_(RTDIFF_STATUS_CONCAT_(rtdiff_statusor_, __LINE__), lhs, expr)

#endif  // RTDIFF_COMMON_BASE_STATUS_MACROS_H_
