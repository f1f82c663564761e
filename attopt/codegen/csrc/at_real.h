/* at_real.h -- scalar type of attopt's generated flight code (C99, libm only).
 *
 * Build with -DATTOPT_FLOAT for single precision; the default is double.  Every module of the
 * generated code uses at_real and the AT_* maths macros, so one switch selects the precision.
 */
#ifndef AT_REAL_H
#define AT_REAL_H

#include <math.h>

#ifdef ATTOPT_FLOAT
typedef float at_real;
#define AT_SQRT sqrtf
#define AT_FABS fabsf
#define AT_SIN sinf
#define AT_COS cosf
#define AT_ATAN2 atan2f
#define AT_EPS 1.1920929e-07f
#define AT_LIT(x) ((float)(x))
#else
typedef double at_real;
#define AT_SQRT sqrt
#define AT_FABS fabs
#define AT_SIN sin
#define AT_COS cos
#define AT_ATAN2 atan2
#define AT_EPS 2.220446049250313e-16
#define AT_LIT(x) (x)
#endif

/* a bound at or beyond AT_INF in magnitude is "no bound" */
#define AT_INF AT_LIT(1e20)

/* C99 classification macro (never build with -ffast-math: it would fold it to 1) */
#define AT_ISFINITE(x) (isfinite(x))

#endif
