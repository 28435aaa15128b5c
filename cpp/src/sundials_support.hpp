/**
 * @file sundials_support.hpp
 * @brief What every CVODES user in the core shares (private to cpp/src): the check helpers
 *        that turn a failed SUNDIALS call into an Error naming the call, the name of a return
 *        flag as an owned string, the RAII deleters of SUNDIALS objects, and the error handler
 *        that keeps CVODES quiet on stderr. The one CVODES wrapper built on them, which owns
 *        and sets up the SUNDIALS objects, is in cvodes.hpp.
 */
#ifndef BALLBEAM_SRC_SUNDIALS_SUPPORT_HPP
#define BALLBEAM_SRC_SUNDIALS_SUPPORT_HPP

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_linearsolver.h>
#include <sundials/sundials_matrix.h>
#include <sundials/sundials_nonlinearsolver.h>

#include <cstdlib>
#include <memory>
#include <string>

#include "ballbeam/error.hpp"

namespace ballbeam::sundials {

/// The name of a CVODES return flag ("CV_TOO_MUCH_WORK"). CVodeGetReturnFlagName returns a
/// string it malloc'd, which the caller owns: it is copied here and freed (LeakSanitizer
/// found 24 bytes lost on every failed integration while it was used directly).
inline std::string flag_name(int flag) {
  const std::unique_ptr<char, decltype(&std::free)> name(CVodeGetReturnFlagName(flag), &std::free);
  return name ? std::string(name.get()) : "CVODES flag " + std::to_string(flag);
}

/// Throw Error naming the SUNDIALS call when it returns a negative flag.
inline void check(int flag, const char* call) {
  if (flag < 0) throw Error(std::string(call) + " failed: " + flag_name(flag));
}

/// Throw Error naming the constructor when it returns null.
template <typename T>
T* check_ptr(T* ptr, const char* call) {
  if (ptr == nullptr) throw Error(std::string(call) + " failed to allocate");
  return ptr;
}

/// CVODES error handler: stores the last message in the std::string at `data` instead of
/// printing it; the caller reports it through its own status and message.
inline void capture_error(int /*code*/, const char* /*module*/, const char* function, char* msg,
                          void* data) {
  auto* last = static_cast<std::string*>(data);
  *last = std::string(function) + ": " + msg;
}

// The deleters leave the int results of SUNContext_Free, SUNLinSolFree and SUNNonlinSolFree
// unread: they run in destructors, which must not throw, and nothing is left to do about a
// free that failed.
struct ContextDeleter {
  void operator()(SUNContext ctx) const { SUNContext_Free(&ctx); }
};
struct VectorDeleter {
  void operator()(_generic_N_Vector* v) const { N_VDestroy(v); }
};
/// An array of `count` vectors from N_VCloneVectorArray.
struct VectorArrayDeleter {
  int count = 0;
  void operator()(N_Vector* vs) const { N_VDestroyVectorArray(vs, count); }
};
struct CvodeDeleter {
  void operator()(void* mem) const { CVodeFree(&mem); }
};
struct MatrixDeleter {
  void operator()(_generic_SUNMatrix* A) const { SUNMatDestroy(A); }
};
struct SolverDeleter {
  void operator()(_generic_SUNLinearSolver* LS) const { SUNLinSolFree(LS); }
};
struct NonlinearSolverDeleter {
  void operator()(_generic_SUNNonlinearSolver* NLS) const { SUNNonlinSolFree(NLS); }
};

}  // namespace ballbeam::sundials

#endif  // BALLBEAM_SRC_SUNDIALS_SUPPORT_HPP
