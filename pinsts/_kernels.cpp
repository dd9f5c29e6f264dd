// pinsts' kernels for x86-64 CPUs with AVX2 and FMA: the forward sensitivity recursion of eqs. (2)-(3),
// the largest share of the robot problem's linearisation, compiled with -mavx2 -mfma so that Eigen's small
// products run four doubles wide with fused multiply-adds (about twice as fast as the SSE2 build of the
// compiled core). pinsts.core hands it to the core (``_core.use_kernels``) where the CPU has both, unless
// PINSTS_CORE_SIMD=baseline; the core's own build of the same source (_recursion.hpp), which rounds
// differently, stays the fallback.
//
// Only Eigen's headers, no Pinocchio, eigenpy or boost.python: those libraries are built for SSE2, where
// Eigen aligns its storage at 16 bytes and here it would at 32, so no Eigen object may cross between this
// module and them. Only raw row-major arrays cross, read through Eigen::Map. The module holds two
// PyCapsules, ``sensitivities`` and ``dense_sensitivities`` (the closed chain's, _dense_recursion.hpp): the
// addresses of pinsts_sensitivities and pinsts_dense_sensitivities.

#include <Python.h>

#include "_dense_recursion.hpp"
#include "_recursion.hpp"

// The recursion of _recursion.hpp (sensitivity_recursion: its arguments), built here for AVX2 and FMA.
extern "C" void pinsts_sensitivities(const double *A, const double *B, const double *EPhi, const double *Kx,
                                     const double *KF, int T, int nx, int nu, int nw, int nv, double dt, int speeds,
                                     int forces, double *Su, double *Uw) {
  sensitivity_recursion(A, B, EPhi, Kx, KF, T, nx, nu, nw, nv, dt, speeds, forces, Su, Uw);
}

// The dense recursion of _dense_recursion.hpp (dense_sensitivity_recursion: its arguments), built here.
extern "C" void pinsts_dense_sensitivities(const double *A, const double *B, const double *EPhi, const double *Kx,
                                           int T, int nx, int nu, int nw, int nq, double *Su, double *Uw) {
  dense_sensitivity_recursion(A, B, EPhi, Kx, T, nx, nu, nw, nq, Su, Uw);
}

static PyModuleDef kernels_module = {PyModuleDef_HEAD_INIT, "_kernels",
                                     "pinsts' AVX2/FMA kernels (pinsts/_kernels.cpp): the capsules `sensitivities`, `dense_sensitivities`.",
                                     -1, nullptr};

PyMODINIT_FUNC PyInit__kernels(void) {
  PyObject *module = PyModule_Create(&kernels_module);
  if (!module) return nullptr;
  PyObject *capsule = PyCapsule_New((void *)&pinsts_sensitivities, "pinsts._kernels.sensitivities", nullptr);
  if (!capsule || PyModule_AddObject(module, "sensitivities", capsule) < 0) {
    Py_XDECREF(capsule);
    Py_DECREF(module);
    return nullptr;
  }
  PyObject *dense = PyCapsule_New((void *)&pinsts_dense_sensitivities, "pinsts._kernels.dense_sensitivities", nullptr);
  if (!dense || PyModule_AddObject(module, "dense_sensitivities", dense) < 0) {
    Py_XDECREF(dense);
    Py_DECREF(module);
    return nullptr;
  }
  return module;
}
