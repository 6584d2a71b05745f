#pragma once
/// @file sundials_context.hpp
/// RAII ownership of a SUNDIALS context, portable across SUNDIALS 6 and 7, and the one helper
/// that checks the return flag of every SUNDIALS call.
///
/// SUNDIALS 6 creates a context from a `void*` communicator (NULL for serial runs); SUNDIALS 7
/// takes a `SUNComm` (SUN_COMM_NULL). Everything else in phrod goes through this class.

#include <string>

#include <sundials/sundials_context.h>
#include <sundials/sundials_types.h>

namespace phrod {

/// Owns one SUNContext; move-only.
class SundialsContext {
 public:
  SundialsContext();
  ~SundialsContext();
  SundialsContext(const SundialsContext&) = delete;
  SundialsContext& operator=(const SundialsContext&) = delete;
  SundialsContext(SundialsContext&& other) noexcept;
  SundialsContext& operator=(SundialsContext&& other) noexcept;

  SUNContext get() const { return context_; }
  operator SUNContext() const { return context_; }

 private:
  SUNContext context_ = nullptr;
};

/// Throws std::runtime_error "<function> failed with flag <flag>" when flag < 0.
void check_sundials_flag(int flag, const char* function);

/// Throws std::runtime_error "<function> returned NULL" when pointer is null.
void check_sundials_pointer(const void* pointer, const char* function);

/// The SUNDIALS version phrod was compiled against, for example "6.4.1".
std::string sundials_version();

}  // namespace phrod
