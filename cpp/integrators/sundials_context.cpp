#include "phrod/integrators/sundials_context.hpp"

#include <sstream>
#include <stdexcept>
#include <utility>

#include <sundials/sundials_config.h>

namespace phrod {

SundialsContext::SundialsContext() {
#if SUNDIALS_VERSION_MAJOR >= 7
  const int flag = SUNContext_Create(SUN_COMM_NULL, &context_);
#else
  const int flag = SUNContext_Create(nullptr, &context_);
#endif
  check_sundials_flag(flag, "SUNContext_Create");
}

SundialsContext::~SundialsContext() {
  if (context_) SUNContext_Free(&context_);
}

SundialsContext::SundialsContext(SundialsContext&& other) noexcept
    : context_(std::exchange(other.context_, nullptr)) {}

SundialsContext& SundialsContext::operator=(SundialsContext&& other) noexcept {
  if (this != &other) {
    if (context_) SUNContext_Free(&context_);
    context_ = std::exchange(other.context_, nullptr);
  }
  return *this;
}

void check_sundials_flag(int flag, const char* function) {
  if (flag < 0) {
    std::ostringstream message;
    message << function << " failed with flag " << flag;
    throw std::runtime_error(message.str());
  }
}

void check_sundials_pointer(const void* pointer, const char* function) {
  if (!pointer) throw std::runtime_error(std::string(function) + " returned NULL");
}

std::string sundials_version() { return SUNDIALS_VERSION; }

}  // namespace phrod
