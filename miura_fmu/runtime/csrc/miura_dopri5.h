/* The Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Norsett & Wanner I, Table II.5.2): the one
 * copy of its coefficients, for every run that takes its steps. The model library's dopri5 (miura_solvers.c)
 * steps with it, and the damping design's forward run and discrete adjoint (design_adjoint.c) step with it
 * and differentiate it.
 *
 *   k_s = F(t + c_s h, x + h sum_{j<s} a_sj k_j),  s = 1..7;   y1 = x + h sum_s b_s k_s  (b = row 7 of a: FSAL)
 *   err = h sum_s e_s k_s,  e = b - b* (b* the embedded 4th-order weights)
 */
#ifndef MIURA_DOPRI5_H
#define MIURA_DOPRI5_H

static const double DP_C[7] = {0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0};
static const double DP_A[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
/* the 5th-order weights b: the last row of a */
#define DP_B (DP_A[6])
/* b - b*: the error weights (the 7th, of F(y1), is -1/40) */
static const double DP_E[7] = {71.0 / 57600, 0.0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200, 22.0 / 525, -1.0 / 40};

#endif
