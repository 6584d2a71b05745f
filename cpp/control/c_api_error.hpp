#pragma once
// Internal to the C API: the per-thread sentence phrod_last_error() returns, written by the
// embedded functions (cpp/control/c_api.cpp, phrod_embedded) and by the host-side derivation
// (cpp/loop/c_api_host.cpp, phrod_core), so that both report through the one phrod_last_error.

namespace phrod::c_api {

/// Records `message` as this thread's last error and returns `code`. `message` must be a string
/// literal (it is kept by pointer, never copied: nothing allocates on the error path).
int fail(int code, const char* message);

/// Clears this thread's last error (a call that succeeded).
void clear_error();

}  // namespace phrod::c_api
