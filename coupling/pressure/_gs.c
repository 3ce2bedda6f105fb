/* Gauss-Seidel sweeps for the pressure solver's V-cycle (coupling/pressure/linalg.py).

   Why not pyamg's gauss_seidel: on the full-scale grid (159 036 unknowns) one of its sweeps
   costs 2.6 matrix-vector products. Each row waits for the row before it (x_i needs x_{i-1},
   its left neighbour), and pyamg divides by the diagonal, which it finds by testing every
   entry of the row: the sweep is one long chain of dependent divisions. Here the diagonal's
   position and its inverse are computed once per matrix (the caller passes them), and the
   rows are visited in K interleaved chains: the unknowns are cut into K consecutive blocks
   and the sweep takes row t of block 0, row t of block 1, ..., then row t+1 of each, so the
   processor overlaps K independent dependency chains. That is still a Gauss-Seidel sweep,
   in another (fixed) order of the rows; the backward sweep visits exactly the reverse order,
   so forward-then-backward is a symmetric smoother and the V-cycle a valid CG
   preconditioner. Measured on the full-scale grid (159 036 unknowns, quiet machine): 0.76 ms
   per sweep with K = 4 against pyamg's 1.45 ms, a matrix-vector product 0.55 ms.

   sweep(indptr, indices, data, diagpos, inv_diag, x, b, forward, chains) -> None
     CSR matrix (int32 indptr and indices, float64 data) with a non-zero diagonal entry in
     every row at data[diagpos[i]]; inv_diag[i] = 1 / data[diagpos[i]]; x (float64,
     updated in place) and b (float64); forward: 1 forward, 0 backward; chains >= 1.
     The matrix may have more columns than rows: the rows of one rank of a distributed level
     (coupling/pressure/distributed.py), its own unknowns first and the ghost values of its
     neighbours' after them, which the sweep reads and does not change. x then holds all
     columns (at least n entries; the caller checks that the column indices lie inside it),
     b the n rows. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

static inline void gs_row(int i, const int *Ap, const int *Aj, const double *Ax, const int *dp,
                          const double *inv, double *x, const double *b)
{
  double s = 0.0;
  const int d = dp[i];
  for (int jj = Ap[i]; jj < d; jj++) s += Ax[jj] * x[Aj[jj]];
  for (int jj = d + 1; jj < Ap[i + 1]; jj++) s += Ax[jj] * x[Aj[jj]];
  x[i] = (b[i] - s) * inv[i];
}

static void gs_sweep(int n, int K, const int *Ap, const int *Aj, const double *Ax, const int *dp,
                     const double *inv, double *x, const double *b, int forward)
{
  const int h = (n + K - 1) / K;
  if (forward) {
    for (int t = 0; t < h; t++)
      for (int c = 0; c < K; c++) {
        const int i = c * h + t;
        if (i < n) gs_row(i, Ap, Aj, Ax, dp, inv, x, b);
      }
  } else {
    for (int t = h - 1; t >= 0; t--)
      for (int c = K - 1; c >= 0; c--) {
        const int i = c * h + t;
        if (i < n) gs_row(i, Ap, Aj, Ax, dp, inv, x, b);
      }
  }
}

/* a C-contiguous buffer of n items of the given struct format ("i" or "d") */
static int get(PyObject *obj, Py_buffer *view, const char *fmt, Py_ssize_t itemsize, int writable,
               const char *name)
{
  if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
    return -1;
  const char *f = view->format ? view->format : "B";
  if (*f == '<' || *f == '=' || *f == '@') f++;
  if (view->itemsize != itemsize || strcmp(f, fmt) != 0 || view->ndim != 1) {
    PyErr_Format(PyExc_TypeError, "_gs.sweep: %s must be a 1-D contiguous array of %s", name,
                 fmt[0] == 'i' ? "int32" : "float64");
    PyBuffer_Release(view);
    return -1;
  }
  return 0;
}

static PyObject *sweep(PyObject *self, PyObject *args)
{
  PyObject *o[7];
  int forward, chains;
  if (!PyArg_ParseTuple(args, "OOOOOOOii", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &forward, &chains))
    return NULL;
  static const char *names[7] = {"indptr", "indices", "data", "diagpos", "inv_diag", "x", "b"};
  static const char *fmts[7] = {"i", "i", "d", "i", "d", "d", "d"};
  Py_buffer v[7];
  int got = 0;
  for (; got < 7; got++)
    if (get(o[got], &v[got], fmts[got], fmts[got][0] == 'i' ? 4 : 8, got == 5, names[got]) < 0) break;
  PyObject *ret = NULL;
  if (got == 7) {
    const Py_ssize_t n = v[0].shape[0] - 1;
    const Py_ssize_t nnz = v[1].shape[0];
    if (n < 0 || v[2].shape[0] != nnz || v[3].shape[0] != n || v[4].shape[0] != n || v[5].shape[0] < n ||
        v[6].shape[0] != n || chains < 1 || n > 0x7fffffff) {
      PyErr_SetString(PyExc_ValueError, "_gs.sweep: inconsistent sizes (indptr n+1, indices and data nnz, "
                                        "diagpos, inv_diag and b n, x at least n) or chains < 1");
    } else {
      const int *Ap = (const int *) v[0].buf;
      if (n > 0 && (Ap[0] != 0 || Ap[n] != nnz)) {
        PyErr_SetString(PyExc_ValueError, "_gs.sweep: indptr does not span indices");
      } else {
        Py_BEGIN_ALLOW_THREADS
        gs_sweep((int) n, chains, Ap, (const int *) v[1].buf, (const double *) v[2].buf, (const int *) v[3].buf,
                 (const double *) v[4].buf, (double *) v[5].buf, (const double *) v[6].buf, forward);
        Py_END_ALLOW_THREADS
        Py_INCREF(Py_None);
        ret = Py_None;
      }
    }
  }
  for (int k = 0; k < got; k++) PyBuffer_Release(&v[k]);
  return ret;
}

static PyMethodDef methods[] = {
  {"sweep", sweep, METH_VARARGS,
   "sweep(indptr, indices, data, diagpos, inv_diag, x, b, forward, chains): one Gauss-Seidel sweep "
   "in place on x, rows in `chains` interleaved blocks (see coupling/pressure/_gs.c)"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_gs", "Gauss-Seidel sweeps (coupling/pressure/_gs.c)",
                                    -1, methods};

PyMODINIT_FUNC PyInit__gs(void) { return PyModule_Create(&module); }
