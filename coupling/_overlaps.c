/* Exact disc/cell overlap areas of one group of discs sharing a stencil size k
   (coupling/geometry.py, disc_cell_overlaps; the formulas are _stencil_overlaps's there).

   Why in C: at full scale (157 425 grains on the 1 mm grid) the numpy form took 60 ms per
   coupling interval, half of it in temporaries of a few elements per disc; the deposition,
   which needs these overlaps every interval, was 10 % of a 2-rank run. Here each disc is one
   pass over its (k+1)^2 stencil corners.

   The operations, and their order, are numpy's in geometry._stencil_overlaps and
   disc_cell_overlaps, each IEEE operation the same (compiled without contraction into fused
   multiply-adds, -ffp-contract=off in setup.py), and atan2 is the C library's. numpy's
   arctan2 is the C library's too where numpy has no vector loop for it (CPUs without
   AVX-512): there the areas are numpy's to the bit (tests/unit/test_geometry_kernel.py);
   elsewhere they differ in the last bits where numpy's vector arctan2 does.

   group(x, y, r, sel, si, sj, k, x0, h, n, areas, cells) -> None
     x, y, r: float64 (N,) disc centres and radii [m]; sel: int64 (m,) the discs of the
     group; si, sj: int64 (m,) the stencil's first cell column and row of each; k >= 1;
     x0: the grid's first edge [m]; h: cell size [m]; n: cells per side; areas: float64
     (m * k * k,) and cells: int64 (m * k * k,) written, indexed [disc][y cell][x cell]
     (cells outside the grid point to n * n). */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846          /* math.pi's double */
#endif

/* H(t) = int_0^t sqrt(r^2 - s^2) ds, as geometry._half_segment: 0.5 (t s + r^2 atan2(t, s)),
   s = sqrt(max((r - t)(r + t), 0)) */
static inline double half_segment(double t, double r)
{
  double q = (r - t) * (r + t);
  double s = sqrt(q > 0.0 ? q : 0.0);
  return 0.5 * (t * s + r * r * atan2(t, s));
}

static inline double clip(double v, double lo, double hi)
{
  /* numpy's clip: minimum(maximum(v, lo), hi) */
  double a = v < lo ? lo : v;
  return a > hi ? hi : a;
}

static inline double sign(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : v); }

/* F: (k+1)^2 corner values, work: 5 (k-1) doubles */
static void disc(double cx, double cy, double r, long si, long sj, int k, double x0, double h, long n,
                 double *F, double *work, double *areas, int64_t *cells)
{
  const int kp1 = k + 1;
  const double quarter = 0.25 * M_PI * r * r;
  memset(F, 0, sizeof(double) * (size_t) kp1 * (size_t) kp1);
  F[k * kp1 + k] = 4.0 * quarter;
  if (k > 1) {
    double *x = work, *hx = work + (k - 1), *ya = work + 2 * (k - 1), *xm = work + 3 * (k - 1),
           *hm = work + 4 * (k - 1);
    const double ex0 = x0 - cx, ey0 = x0 - cy;
    for (int a = 1; a < k; a++) {              /* interior edges */
      const double ex = ex0 + (double) (si + a) * h;
      const double ey = ey0 + (double) (sj + a) * h;
      const double xa = clip(ex, -r, r), yb = clip(ey, -r, r);
      const double hxa = half_segment(xa, r), hyb = half_segment(yb, r);
      x[a - 1] = xa;
      hx[a - 1] = hxa;
      F[k * kp1 + a] = 2.0 * hxa + 2.0 * quarter;      /* F(x, r) = S(x) */
      F[a * kp1 + k] = 2.0 * hyb + 2.0 * quarter;      /* F(r, y) = S(y) */
      const double yab = fabs(yb);
      const double q = (r - yab) * (r + yab);
      const double xmb = sqrt(q > 0.0 ? q : 0.0);
      ya[a - 1] = yb;                                  /* y itself: its sign is needed below */
      xm[a - 1] = xmb;
      hm[a - 1] = half_segment(xmb, r);
    }
    for (int b = 1; b < k; b++) {                      /* rows: y edges */
      const double y = ya[b - 1], yab = fabs(y), XM = xm[b - 1], HM = hm[b - 1];
      const double row_term = quarter + yab * XM - HM;
      const double sy = sign(y);
      for (int a = 1; a < k; a++) {                    /* columns: x edges */
        const double X = x[a - 1];
        double lo = X > -XM ? X : -XM;                 /* numpy's maximum, then minimum */
        lo = lo < XM ? lo : XM;
        double M = yab * lo;
        M += fabs(X) > XM ? hx[a - 1] - sign(X) * HM : 0.0;
        M += row_term;
        M *= sy;
        M += hx[a - 1] + quarter;
        F[b * kp1 + a] = M;
      }
    }
  }
  /* the mixed second difference over the cell corners, kept non-negative */
  for (int j = 0; j < k; j++)
    for (int i = 0; i < k; i++) {
      const double d1 = F[(j + 1) * kp1 + i + 1] - F[(j + 1) * kp1 + i];
      const double d0 = F[j * kp1 + i + 1] - F[j * kp1 + i];
      const double A = d1 - d0;
      areas[j * k + i] = A > 0.0 ? A : 0.0;
      const long ii = si + i, jj = sj + j;
      cells[j * k + i] = (ii >= 0 && ii < n && jj >= 0 && jj < n) ? (int64_t) (jj * n + ii) : (int64_t) (n * n);
    }
}

static int get(PyObject *obj, Py_buffer *view, const char *fmt, int writable, const char *name)
{
  if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
    return -1;
  const char *f = view->format ? view->format : "B";
  if (*f == '<' || *f == '=' || *f == '@') f++;
  const int ok_fmt = fmt[0] == 'd' ? strcmp(f, "d") == 0 : (strcmp(f, "q") == 0 || strcmp(f, "l") == 0);
  if (view->itemsize != 8 || !ok_fmt || view->ndim != 1) {
    PyErr_Format(PyExc_TypeError, "_overlaps.group: %s must be a 1-D contiguous array of %s", name,
                 fmt[0] == 'd' ? "float64" : "int64");
    PyBuffer_Release(view);
    return -1;
  }
  return 0;
}

static PyObject *group(PyObject *self, PyObject *args)
{
  PyObject *o[8];
  int k;
  double x0, h;
  long n;
  if (!PyArg_ParseTuple(args, "OOOOOOiddlOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &k, &x0, &h, &n,
                        &o[6], &o[7]))
    return NULL;
  static const char *names[8] = {"x", "y", "r", "sel", "si", "sj", "areas", "cells"};
  static const char *fmts[8] = {"d", "d", "d", "q", "q", "q", "d", "q"};
  Py_buffer v[8];
  int got = 0;
  for (; got < 8; got++)
    if (get(o[got], &v[got], fmts[got], got >= 6, names[got]) < 0) break;
  PyObject *ret = NULL;
  if (got == 8) {
    const Py_ssize_t N = v[0].shape[0], m = v[3].shape[0];
    if (k < 1 || k > 100000 || n < 1 || v[1].shape[0] != N || v[2].shape[0] != N || v[4].shape[0] != m ||
        v[5].shape[0] != m || v[6].shape[0] != m * k * k || v[7].shape[0] != m * k * k) {
      PyErr_SetString(PyExc_ValueError, "_overlaps.group: inconsistent sizes (x, y, r N; sel, si, sj m; "
                                        "areas and cells m k^2; k >= 1, n >= 1)");
    } else {
      const int64_t *sel = (const int64_t *) v[3].buf;
      int bad = 0;
      for (Py_ssize_t g = 0; g < m; g++)
        if (sel[g] < 0 || sel[g] >= N) { bad = 1; break; }
      const size_t kp1 = (size_t) k + 1;
      double *F = bad ? NULL : malloc(sizeof(double) * (kp1 * kp1 + 5 * kp1));
      if (bad) {
        PyErr_SetString(PyExc_IndexError, "_overlaps.group: sel holds an index outside x");
      } else if (!F) {
        PyErr_NoMemory();
      } else {
        const double *x = v[0].buf, *y = v[1].buf, *r = v[2].buf;
        const int64_t *si = v[4].buf, *sj = v[5].buf;
        double *areas = v[6].buf;
        int64_t *cells = v[7].buf;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t g = 0; g < m; g++) {
          const int64_t d = sel[g];
          disc(x[d], y[d], r[d], (long) si[g], (long) sj[g], k, x0, h, n, F, F + kp1 * kp1,
               areas + g * (Py_ssize_t) k * k, cells + g * (Py_ssize_t) k * k);
        }
        Py_END_ALLOW_THREADS
        free(F);
        Py_INCREF(Py_None);
        ret = Py_None;
      }
    }
  }
  for (int i = 0; i < got; i++) PyBuffer_Release(&v[i]);
  return ret;
}

static PyMethodDef methods[] = {
  {"group", group, METH_VARARGS,
   "group(x, y, r, sel, si, sj, k, x0, h, n, areas, cells): the overlap areas and cells of the discs sel "
   "on their k x k stencils (see coupling/_overlaps.c)"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_overlaps",
                                    "Disc/cell overlap areas (coupling/_overlaps.c)", -1, methods};

PyMODINIT_FUNC PyInit__overlaps(void) { return PyModule_Create(&module); }
