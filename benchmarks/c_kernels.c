/* The C loops that issue 13 compares hrcmap's kernels with (benchmarks/bench_core.py
 * compiles this file with `cc -O3 -march=native` and calls it through ctypes).
 *
 * Both step the coupled 4-state linear ensemble of model.md §1 for n points (state held
 * per component, points contiguous), in blocks of B points so that state and per-point
 * data stay in L1, and keep the peak |F| = |K_HR (x_R + x_H)| over all steps, as
 * hrcmap's kernel does. */
#include <stddef.h>

#define B 256

/* Exact (ZOH) map: x <- x + G x + c, G (16 x n, row-major per entry), c (4 x n). */
void exact_map(size_t n, size_t steps, const double *G, const double *c, double k_hr,
               double *x, double *peak) {
  for (size_t lo = 0; lo < n; lo += B) {
    size_t m = n - lo < B ? n - lo : B;
    double x0[B], x1[B], x2[B], x3[B], pk[B], g[16][B], cc[4][B];
    for (size_t i = 0; i < m; i++) {
      x0[i] = x[lo + i]; x1[i] = x[n + lo + i]; x2[i] = x[2 * n + lo + i];
      x3[i] = x[3 * n + lo + i]; pk[i] = 0.0;
      for (int e = 0; e < 16; e++) g[e][i] = G[e * n + lo + i];
      for (int e = 0; e < 4; e++) cc[e][i] = c[e * n + lo + i];
    }
    for (size_t k = 0; k < steps; k++) {
      for (size_t i = 0; i < m; i++) {
        double a0 = x0[i], a1 = x1[i], a2 = x2[i], a3 = x3[i];
        double n0 = a0 + g[0][i] * a0 + g[1][i] * a1 + g[2][i] * a2 + g[3][i] * a3 + cc[0][i];
        double n1 = a1 + g[4][i] * a0 + g[5][i] * a1 + g[6][i] * a2 + g[7][i] * a3 + cc[1][i];
        double n2 = a2 + g[8][i] * a0 + g[9][i] * a1 + g[10][i] * a2 + g[11][i] * a3 + cc[2][i];
        double n3 = a3 + g[12][i] * a0 + g[13][i] * a1 + g[14][i] * a2 + g[15][i] * a3 + cc[3][i];
        x0[i] = n0; x1[i] = n1; x2[i] = n2; x3[i] = n3;
        double f = k_hr * (n0 + n1);
        f = f < 0 ? -f : f;
        pk[i] = pk[i] > f ? pk[i] : f;
      }
    }
    for (size_t i = 0; i < m; i++) {
      x[lo + i] = x0[i]; x[n + lo + i] = x1[i]; x[2 * n + lo + i] = x2[i];
      x[3 * n + lo + i] = x3[i]; peak[lo + i] = pk[i];
    }
  }
}

/* Classical RK4 of Z23 eqs. 2-3 (F = -K_HR (x_R + x_H)) with per-point K_Rp, K_Rf. */
void rk4(size_t n, size_t steps, double dt, const double *kp_, const double *kf_, double kd,
         double khp, double khd, double khf, double khr, double xrr, double xhr, double *x,
         double *peak) {
#define ACC(p0, p1, p2, p3, r2, r3) { double F = -khr * (p0 + p1); \
    r2 = -kp * (p0 - xrr) - kd * p2 + kf * F; r3 = -khp * (p1 - xhr) - khd * p3 + khf * F; }
  for (size_t lo = 0; lo < n; lo += B) {
    size_t m = n - lo < B ? n - lo : B;
    double x0[B], x1[B], x2[B], x3[B], pk[B];
    for (size_t i = 0; i < m; i++) {
      x0[i] = x[lo + i]; x1[i] = x[n + lo + i]; x2[i] = x[2 * n + lo + i];
      x3[i] = x[3 * n + lo + i]; pk[i] = 0.0;
    }
    for (size_t k = 0; k < steps; k++) {
      for (size_t i = 0; i < m; i++) {
        double kp = kp_[lo + i], kf = kf_[lo + i];
        double X0 = x0[i], X1 = x1[i], X2 = x2[i], X3 = x3[i];
        double a2, a3, b2, b3, c2, c3, d2, d3;
        ACC(X0, X1, X2, X3, a2, a3);
        double y0 = X0 + dt / 2 * X2, y1 = X1 + dt / 2 * X3;
        double y2 = X2 + dt / 2 * a2, y3 = X3 + dt / 2 * a3;
        ACC(y0, y1, y2, y3, b2, b3);
        double b0 = y2, b1 = y3;
        y0 = X0 + dt / 2 * b0; y1 = X1 + dt / 2 * b1; y2 = X2 + dt / 2 * b2; y3 = X3 + dt / 2 * b3;
        ACC(y0, y1, y2, y3, c2, c3);
        double c0 = y2, c1 = y3;
        y0 = X0 + dt * c0; y1 = X1 + dt * c1; y2 = X2 + dt * c2; y3 = X3 + dt * c3;
        ACC(y0, y1, y2, y3, d2, d3);
        X0 += dt / 6 * (X2 + 2 * b0 + 2 * c0 + y2);
        X1 += dt / 6 * (X3 + 2 * b1 + 2 * c1 + y3);
        X2 += dt / 6 * (a2 + 2 * b2 + 2 * c2 + d2);
        X3 += dt / 6 * (a3 + 2 * b3 + 2 * c3 + d3);
        x0[i] = X0; x1[i] = X1; x2[i] = X2; x3[i] = X3;
        double f = khr * (X0 + X1);
        f = f < 0 ? -f : f;
        pk[i] = pk[i] > f ? pk[i] : f;
      }
    }
    for (size_t i = 0; i < m; i++) {
      x[lo + i] = x0[i]; x[n + lo + i] = x1[i]; x[2 * n + lo + i] = x2[i];
      x[3 * n + lo + i] = x3[i]; peak[lo + i] = pk[i];
    }
  }
}
