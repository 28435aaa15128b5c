#include "cvodes.hpp"

#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include <algorithm>

namespace ballbeam::sundials {

Cvodes::Cvodes(const CvodesSetup& setup) : n_(setup.n) {
  SUNContext ctx = nullptr;
  check(SUNContext_Create(nullptr, &ctx), "SUNContext_Create");
  ctx_.reset(ctx);
  y_.reset(check_ptr(N_VNew_Serial(n_, ctx), "N_VNew_Serial"));
  if (setup.fused_ops)
    check(N_VEnableFusedOps_Serial(y_.get(), SUNTRUE), "N_VEnableFusedOps_Serial");
  N_VConst(0.0, y_.get());
  if (setup.y0 != nullptr) std::copy(setup.y0, setup.y0 + n_, N_VGetArrayPointer(y_.get()));
  if (setup.quadrature != nullptr) {
    q_.reset(check_ptr(N_VNew_Serial(1, ctx), "N_VNew_Serial"));
    N_VConst(0.0, q_.get());
  }
  if (setup.sensitivities != nullptr) {
    // Clones of y, so with its fused operations; zero until a request seeds them.
    yS_ = std::unique_ptr<N_Vector, VectorArrayDeleter>(
        check_ptr(N_VCloneVectorArray(n_, y_.get()), "N_VCloneVectorArray"),
        VectorArrayDeleter{n_});
    for (int i = 0; i < n_; ++i) N_VConst(0.0, yS_.get()[i]);
  }

  mem_.reset(check_ptr(CVodeCreate(setup.lmm, ctx), "CVodeCreate"));
  void* mem = mem_.get();
  check(CVodeSetErrHandlerFn(mem, capture_error, &last_error_), "CVodeSetErrHandlerFn");
  check(CVodeInit(mem, setup.rhs, setup.t0, y_.get()), "CVodeInit");
  check(CVodeSetUserData(mem, setup.user_data), "CVodeSetUserData");
  check(CVodeSetMaxNumSteps(mem, setup.max_steps), "CVodeSetMaxNumSteps");
  set_corrector(setup);
  if (q_) check(CVodeQuadInit(mem, setup.quadrature, q_.get()), "CVodeQuadInit");
  if (yS_) {
    check(CVodeSensInit(mem, n_, CV_STAGGERED, setup.sensitivities, yS_.get()), "CVodeSensInit");
  }
  if (yS_ && !newton()) {
    NLS_sens_.reset(check_ptr(SUNNonlinSol_FixedPointSens(n_, y_.get(), 0, ctx),
                              "SUNNonlinSol_FixedPointSens"));
    check(CVodeSetNonlinearSolverSensStg(mem, NLS_sens_.get()), "CVodeSetNonlinearSolverSensStg");
  }
  if (setup.roots != nullptr)
    check(CVodeRootInit(mem, setup.n_roots, setup.roots), "CVodeRootInit");
  set_tolerances(setup.rtol, setup.atol);
}

void Cvodes::set_corrector(const CvodesSetup& setup) {
  SUNContext ctx = ctx_.get();
  void* mem = mem_.get();
  if (setup.jac != nullptr) {
    A_.reset(check_ptr(SUNDenseMatrix(n_, n_, ctx), "SUNDenseMatrix"));
    LS_.reset(check_ptr(SUNLinSol_Dense(y_.get(), A_.get(), ctx), "SUNLinSol_Dense"));
    check(CVodeSetLinearSolver(mem, LS_.get(), A_.get()), "CVodeSetLinearSolver");
    check(CVodeSetJacFn(mem, setup.jac), "CVodeSetJacFn");
  } else {
    NLS_.reset(check_ptr(SUNNonlinSol_FixedPoint(y_.get(), 0, ctx), "SUNNonlinSol_FixedPoint"));
    check(CVodeSetNonlinearSolver(mem, NLS_.get()), "CVodeSetNonlinearSolver");
  }
}

void Cvodes::set_tolerances(double rtol, double atol) {
  void* mem = mem_.get();
  check(CVodeSStolerances(mem, rtol, atol), "CVodeSStolerances");
  if (q_) check(CVodeQuadSStolerances(mem, rtol, atol), "CVodeQuadSStolerances");
  if (yS_) {
    // Sensitivities take their tolerances from the state's (CVODES's estimate) and are in
    // the error test: near the target of a shooting segment the state is small and smooth,
    // and steps chosen for it alone can leave G = dz/dz0, which still varies there, badly wrong.
    check(CVodeSensEEtolerances(mem), "CVodeSensEEtolerances");
    check(CVodeSetSensErrCon(mem, SUNTRUE), "CVodeSetSensErrCon");
  }
}

long Cvodes::counter(int (*get)(void*, long*), const char* call) const {
  long value = 0;
  check(get(mem_.get(), &value), call);
  return value;
}

double Cvodes::current_time() const {
  sunrealtype t = 0.0;
  check(CVodeGetCurrentTime(mem_.get(), &t), "CVodeGetCurrentTime");
  return t;
}

}  // namespace ballbeam::sundials
