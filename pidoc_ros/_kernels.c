/* Fused elementwise kernels of one tanh layer in Taylor mode (see network.py).
 *
 * Forward, per element, from the layer's matrix product z (bias not yet added), z', z'':
 *     y = tanh(z + b), g = 1 - y^2, q = y z', r = z'' - 2 q z'
 *     out = (y, g z', g r);  z' stays, q and r overwrite z and z'' for the adjoint.
 * Adjoint, from the adjoint a = (a0, a1, a2) of out, into p = that of (z, z', z''):
 *     p2 = g a2,  p1 = g a1 - 4 q p2,  p0 = g (a0 - 2 q a1 - 2 a2 (y r + y' z'))
 * One pass over memory each, where the same lines as separate tensor operations take
 * about ten.
 */
#include <math.h>
#include <stddef.h>

/* every (row, col) of one (rows, cols) stream; rows split among threads, cols vectorised */
#define FOR_EACH_ELEMENT(rows, cols, threads)                                              \
    _Pragma("omp parallel for schedule(static) num_threads(threads)")                     \
    for (long row = 0; row < rows; ++row)                                                 \
        _Pragma("omp simd")                                                               \
        for (long col = 0; col < cols; ++col)

#define TAYLOR_KERNELS(T, SUFFIX, TANH)                                                    \
void tanh_forward_##SUFFIX(T *restrict z, const T *restrict bias, T *restrict out,        \
                           long rows, long cols, int threads) {                           \
    const long m = rows * cols;                                                           \
    FOR_EACH_ELEMENT(rows, cols, threads) {                                               \
            const long i = row * cols + col;                                              \
            const T y = TANH(z[i] + bias[col]);                                           \
            const T g = 1 - y * y;                                                        \
            const T slope = z[m + i];                                                     \
            const T q = y * slope;                                                        \
            const T r = z[2 * m + i] - 2 * q * slope;                                     \
            out[i] = y;                                                                   \
            out[m + i] = g * slope;                                                       \
            out[2 * m + i] = g * r;                                                       \
            z[i] = q;                                                                     \
            z[2 * m + i] = r;                                                             \
    }                                                                                     \
}                                                                                         \
void tanh_adjoint_##SUFFIX(const T *restrict a, const T *restrict out,                    \
                           const T *restrict z, T *restrict p, long rows, long cols,      \
                           int threads) {                                                 \
    const long m = rows * cols;                                                           \
    FOR_EACH_ELEMENT(rows, cols, threads) {                                               \
            const long i = row * cols + col;                                              \
            const T y = out[i], y_slope = out[m + i];                                     \
            const T q = z[i], slope = z[m + i], r = z[2 * m + i];                         \
            const T g = 1 - y * y;                                                        \
            const T a0 = a[i], a1 = a[m + i], a2 = a[2 * m + i];                          \
            const T p2 = g * a2;                                                          \
            p[2 * m + i] = p2;                                                            \
            p[m + i] = g * a1 - 4 * q * p2;                                               \
            p[i] = g * (a0 - 2 * q * a1 - 2 * a2 * (y * r + y_slope * slope));            \
    }                                                                                     \
}

TAYLOR_KERNELS(float, f32, tanhf)
TAYLOR_KERNELS(double, f64, tanh)
