"""Compiled (numba) loops: the whole estimator step, and the history stack on its own.

Two kernels only, both ``@njit(cache=True)``, to keep compile time small:

* `run_kernel` runs the estimator over a block of samples (MRAS + CL with any stack, or RLS);
  all state lives in arrays the caller owns, so calling it on consecutive blocks gives exactly
  the same numbers as one call on the whole signal.
* `stack_kernel` pushes points into a history stack and reports where each one went (used by
  `estimator.stacks.GramStack` and the tests against the slow reference).

Nothing is allocated per sample: scratch space is passed in. Array layouts are described by the
index constants below and built by `estimator.core`.

References
----------
Hong, J., Laflamme, S., Dodson, J., Joyce, B. (2021), Online parameter estimation under
non-persistent excitations for high-rate dynamic systems, MSSP (Sections 3, 3.1, Algorithm 1).
Chowdhary, G., Johnson, E. (2011), A singular value maximizing data recording algorithm for
concurrent learning, American Control Conference.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Methods (ints[I_METHOD]).
METHOD_MRAS = 0
METHOD_RLS = 1
# Stacks (ints[I_STACK]).
STACK_NONE = 0
STACK_SVMAX = 1
STACK_FIFO = 2
STACK_SVMAX_RESET = 3
STACK_EXPONENTIAL = 4
STACK_CODES = {"none": STACK_NONE, "svmax": STACK_SVMAX, "fifo": STACK_FIFO,
               "svmax-reset": STACK_SVMAX_RESET, "exponential": STACK_EXPONENTIAL}

# The state and configuration travel in five arrays (few arguments: numba's dispatcher costs
# about 0.1 us per argument, which is what an online call per sample pays).
# ints: integer configuration, then integer state.
I_METHOD = 0
I_STACK = 1
I_RESET_N = 2   # svmax-reset: consecutive inconsistent samples that empty the stack
S_COUNT = 3     # points stored in the stack
S_LAST = 4      # column of the last stored point (sigma_p of Algorithm 1)
S_HEAD = 5      # oldest column (fifo)
S_INIT = 6      # observer initialised from the first finite sample
S_SKIPPED = 7   # non-finite samples skipped
S_RUN = 8       # svmax-reset: current run of inconsistent samples
S_RESETS = 9    # svmax-reset: number of resets so far
N_INTS = 10
INT_STATE = slice(S_COUNT, N_INTS)
# floats: scalar configuration, then scalar state.
F_DT = 0
F_CL = 1        # gamma, the concurrent-learning gain
F_EPS = 2       # novelty threshold of Algorithm 1
F_KX = 3        # kappa = kx * x + kv * v (the known part of the acceleration)
F_KV = 4
F_L0 = 5        # observer gain L
F_L1 = 6
F_PB0 = 7       # P b
F_PB1 = 8
F_RLS_LAMBDA = 9
F_RLS_PMAX = 10  # bound on the trace of the RLS covariance (no wind-up)
F_RESET_THR = 11  # svmax-reset: relative prediction error that counts as inconsistent
F_MEM_LAMBDA = 12  # exponential: per-sample forgetting factor of G and c
T_ZHAT0 = 13    # observer state zhat = [x, v]
T_ZHAT1 = 14
T_LAMMIN = 15   # smallest eigenvalue of the stack's Gram matrix G
T_SINCE = 16    # samples since the last motion reset (memory grows from 1 sample to its setting)
N_FLOATS = 17
#: T_SINCE of an estimator that has never been reset: the growing memory is long past its cap.
NEVER_RESET = 1.0e12
FLOAT_STATE = slice(T_ZHAT0, N_FLOATS)
# vecs (rows of length P): configuration, state, scratch.
R_BX = 0        # sigma = bx * x + bv * v
R_BV = 1
R_GAMMA = 2     # diagonal of Gamma
R_LO = 3        # projection box
R_HI = 4
V_THETA = 5     # the estimate
V_CV = 6        # c = sum_j sigma_j y_j
W_SIGMA = 7
W_EV = 8
W_AUX = 9
W_TNEW = 10
N_VECS = 11
VEC_STATE = slice(V_THETA, V_CV + 1)
# mats (P x P): state, scratch.
M_G = 0         # G = sum_j sigma_j sigma_j^T
M_COV = 1       # RLS covariance
M_CAND = 2
M_SCRATCH = 3
M_SYS = 4
N_MATS = 5
MAT_STATE = slice(M_G, M_COV + 1)
# hy ((P + 1) x J): rows 0..P-1 the stack H, row P the stored targets y_j.
# Relative tolerance on Gram eigenvalues for the rank test of Algorithm 1 (line 1): the Gram
# matrix's eigenvalues are only accurate to about 1e-16 lambda_max, so 1e-10 is far above noise.
RANK_RTOL = 1.0e-10


@njit(cache=True)
def _jacobi_eigvals(a, n, ev):
    """Eigenvalues of the symmetric n x n matrix in a[:n, :n] (overwritten) into ev[:n]."""
    for _sweep in range(60):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if off == 0.0 or off <= 1e-32 * sum_diag2(a, n):
            break
        for p in range(n):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp = a[k, p]
                    akq = a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):
                    apk = a[p, k]
                    aqk = a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
    for i in range(n):
        ev[i] = a[i, i]


@njit(cache=True)
def sum_diag2(a, n):
    """Sum of squared diagonal entries of a[:n, :n]."""
    s = 0.0
    for i in range(n):
        s += a[i, i] * a[i, i]
    return s


@njit(cache=True)
def _eig_extremes(g, n, scratch, ev):
    """(lambda_min, lambda_max) of the symmetric n x n matrix g; ev[:n] gets all eigenvalues.

    Closed form for n <= 2 (lambda_min = det / lambda_max avoids the cancellation of the usual
    formula); cyclic Jacobi on a scratch copy otherwise.
    """
    if n == 1:
        ev[0] = g[0, 0]
        return g[0, 0], g[0, 0]
    if n == 2:
        a = g[0, 0]
        b = g[0, 1]
        d = g[1, 1]
        half = 0.5 * (a - d)
        lmax = 0.5 * (a + d) + math.sqrt(half * half + b * b)
        lmin = (a * d - b * b) / lmax if lmax > 0.0 else 0.0
        ev[0] = lmin
        ev[1] = lmax
        return lmin, lmax
    for i in range(n):
        for j in range(n):
            scratch[i, j] = g[i, j]
    _jacobi_eigvals(scratch, n, ev)
    lmin = ev[0]
    lmax = ev[0]
    for i in range(1, n):
        lmin = min(lmin, ev[i])
        lmax = max(lmax, ev[i])
    return lmin, lmax


@njit(cache=True)
def _rank(g, n, scratch, ev):
    """Numerical rank of the symmetric positive semi-definite Gram matrix g."""
    _, lmax = _eig_extremes(g, n, scratch, ev)
    if lmax <= 0.0:
        return 0
    r = 0
    for i in range(n):
        if ev[i] > RANK_RTOL * lmax:
            r += 1
    return r


@njit(cache=True)
def _rebuild(hy, count, g, cv):
    """G = sum_j h_j h_j^T and c = sum_j h_j y_j from the stored columns.

    Rebuilt from the columns after each change (O(J P^2), the same order as scoring the J
    candidates) instead of rank-2 downdates, so that rounding does not accumulate over hours.
    """
    p = g.shape[0]
    for i in range(p):
        cv[i] = 0.0
        for k in range(p):
            g[i, k] = 0.0
    for j in range(count):
        yj = hy[p, j]
        for i in range(p):
            hij = hy[i, j]
            cv[i] += hij * yj
            for k in range(p):
                g[i, k] += hij * hy[k, j]


@njit(cache=True)
def _store(hy, col, sigma, y, ints, floats, vecs, mats):
    """Write the point into column col and refresh G, c and lambda_min."""
    p = sigma.shape[0]
    for i in range(p):
        hy[i, col] = sigma[i]
    hy[p, col] = y
    ints[S_LAST] = col
    g = mats[M_G]
    _rebuild(hy, ints[S_COUNT], g, vecs[V_CV])
    if ints[S_COUNT] >= p:
        lmin, _ = _eig_extremes(g, p, mats[M_SCRATCH], vecs[W_EV])
        floats[T_LAMMIN] = lmin
    else:
        floats[T_LAMMIN] = 0.0


@njit(cache=True)
def _rank_raised(g, sigma, p, mats, vecs):
    """rank(G + sigma sigma^T) > rank(G), i.e. rank[H, sigma] > rank(H)."""
    cand = mats[M_CAND]
    for i in range(p):
        for k in range(p):
            cand[i, k] = g[i, k] + sigma[i] * sigma[k]
    r_new = _rank(cand, p, mats[M_SCRATCH], vecs[W_EV])
    return r_new > _rank(g, p, mats[M_SCRATCH], vecs[W_EV])


@njit(cache=True)
def _best_replacement(hy, sigma, p, jmax, g, mats, vecs):
    """Column whose replacement by sigma maximises lambda_min of the Gram matrix, and that value.

    Replacing column j changes G by the rank-2 update - h_j h_j^T + sigma sigma^T. P = 1 and
    P = 2 are written out with scalars (closed-form eigenvalue), general P uses Jacobi.
    """
    best = -np.inf
    best_col = -1
    if p == 1:
        base = g[0, 0] + sigma[0] * sigma[0]
        for j in range(jmax):
            lmin = base - hy[0, j] * hy[0, j]
            if lmin > best:
                best = lmin
                best_col = j
        return best_col, best
    if p == 2:
        s0 = sigma[0]
        s1 = sigma[1]
        b00 = g[0, 0] + s0 * s0
        b01 = g[0, 1] + s0 * s1
        b11 = g[1, 1] + s1 * s1
        for j in range(jmax):
            h0 = hy[0, j]
            h1 = hy[1, j]
            a = b00 - h0 * h0
            b = b01 - h0 * h1
            d = b11 - h1 * h1
            half = 0.5 * (a - d)
            lmax = 0.5 * (a + d) + math.sqrt(half * half + b * b)
            lmin = (a * d - b * b) / lmax if lmax > 0.0 else 0.0
            if lmin > best:
                best = lmin
                best_col = j
        return best_col, best
    cand = mats[M_CAND]
    for j in range(jmax):
        for i in range(p):
            hij = hy[i, j]
            si = sigma[i]
            for k in range(p):
                cand[i, k] = g[i, k] - hij * hy[k, j] + si * sigma[k]
        lmin, _ = _eig_extremes(cand, p, mats[M_SCRATCH], vecs[W_EV])
        if lmin > best:
            best = lmin
            best_col = j
    return best_col, best


@njit(cache=True)
def _check_reset(sigma, y, hy, ints, floats, vecs, mats):
    """svmax-reset: empty the stack when new data stop fitting the stored data.

    The stack's own least-squares fit theta_s = G^-1 c predicts the new point; when
    |theta_s^T sigma - y| exceeds F_RESET_THR times the RMS of the stored targets for I_RESET_N
    consecutive samples, the stored data describe another system (the parameters changed) and
    the stack is emptied. A single-sample impulse (the unmeasured force) does not trigger it.
    """
    p = sigma.shape[0]
    count = ints[S_COUNT]
    g = mats[M_G]
    trace = 0.0
    for i in range(p):
        trace += g[i, i]
    if count < p or not floats[T_LAMMIN] > RANK_RTOL * trace:
        ints[S_RUN] = 0
        return
    ts = vecs[W_TNEW]  # scratch here: run_kernel writes it only after the stack update
    if p == 1:
        ts[0] = vecs[V_CV, 0] / g[0, 0]
    elif p == 2:
        det = g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0]
        ts[0] = (vecs[V_CV, 0] * g[1, 1] - g[0, 1] * vecs[V_CV, 1]) / det
        ts[1] = (g[0, 0] * vecs[V_CV, 1] - g[1, 0] * vecs[V_CV, 0]) / det
    else:
        m = mats[M_CAND]
        rhs = vecs[W_EV]
        for i in range(p):
            rhs[i] = vecs[V_CV, i]
            for k in range(p):
                m[i, k] = g[i, k]
        _solve_inplace(m, rhs, p, ts)
    e = -y
    for i in range(p):
        e += ts[i] * sigma[i]
    ms = 0.0
    for j in range(count):
        ms += hy[p, j] * hy[p, j]
    ms /= count
    thr = floats[F_RESET_THR]
    if e * e > thr * thr * ms:
        ints[S_RUN] += 1
    else:
        ints[S_RUN] = 0
    if ints[S_RUN] >= ints[I_RESET_N]:
        ints[S_COUNT] = 0
        ints[S_HEAD] = 0
        ints[S_RUN] = 0
        ints[S_RESETS] += 1
        floats[T_LAMMIN] = 0.0
        for i in range(p):
            vecs[V_CV, i] = 0.0
            for k in range(p):
                g[i, k] = 0.0


@njit(cache=True)
def _exponential_push(sigma, y, ints, floats, vecs, mats):
    """Exponentially forgetting history: G <- lambda G + sigma sigma^T, c <- lambda c + sigma y.

    No columns are stored: every sample enters (the novelty test does not apply) and the past
    fades with the time constant T = -dt / ln(lambda), whether or not the signal is excited.
    Returns 0 (the point is always taken in).
    """
    p = sigma.shape[0]
    lam = floats[F_MEM_LAMBDA]
    grow = 1.0 - 1.0 / (floats[T_SINCE] + 1.0)  # after a motion reset: a window growing to T
    if grow < lam:
        lam = grow
    g = mats[M_G]
    cv = vecs[V_CV]
    for i in range(p):
        cv[i] = lam * cv[i] + sigma[i] * y
        for k in range(p):
            g[i, k] = lam * g[i, k] + sigma[i] * sigma[k]
    if ints[S_COUNT] < p:
        ints[S_COUNT] += 1
    lmin, _ = _eig_extremes(g, p, mats[M_SCRATCH], vecs[W_EV])
    floats[T_LAMMIN] = lmin
    return 0


@njit(cache=True)
def stack_push(kind, eps, sigma, y, hy, ints, floats, vecs, mats):
    """Offer one point (sigma, y = a - kappa) to the history stack; return its column or -1.

    Algorithm 1 of Hong et al. (2021) after Chowdhary & Johnson (2011), corrected: the point
    is considered if it is novel, ||sigma - sigma_p|| / ||sigma|| >= eps, or raises the rank
    (line 1); a zero sigma never enters. While the stack is not full it is appended. When full,
    ``svmax`` tries it in every column j (line 12: column j, not J) and keeps the replacement
    with the largest minimum singular value if that beats the current one; ``fifo`` replaces the
    oldest column, so the stack forgets.

    The minimum singular value of the P x J stack H is sqrt(lambda_min(H H^T)); replacing column
    j is a rank-2 update of the P x P Gram matrix, so scoring all candidates costs O(J P^2).
    """
    p = sigma.shape[0]
    jmax = hy.shape[1]
    if kind == STACK_EXPONENTIAL:
        return _exponential_push(sigma, y, ints, floats, vecs, mats)
    if kind == STACK_SVMAX_RESET:
        _check_reset(sigma, y, hy, ints, floats, vecs, mats)
    count = ints[S_COUNT]
    g = mats[M_G]
    nrm2 = 0.0
    for i in range(p):
        nrm2 += sigma[i] * sigma[i]
    if not nrm2 > 0.0:
        return -1
    accept = count == 0
    if not accept:
        last = ints[S_LAST]
        d2 = 0.0
        for i in range(p):
            d = sigma[i] - hy[i, last]
            d2 += d * d
        accept = d2 >= eps * eps * nrm2
        if not accept:
            # Not novel: it may still raise the rank, which is only possible while rank(H) < P,
            # i.e. lambda_min <= RANK_RTOL lambda_max (<= RANK_RTOL trace G): test only then.
            trace = 0.0
            for i in range(p):
                trace += g[i, i]
            if count < p or floats[T_LAMMIN] <= RANK_RTOL * trace:
                accept = _rank_raised(g, sigma, p, mats, vecs)
    if not accept:
        return -1
    if count < jmax:
        ints[S_COUNT] = count + 1
        _store(hy, count, sigma, y, ints, floats, vecs, mats)
        return count
    if kind == STACK_FIFO:
        col = ints[S_HEAD]
        ints[S_HEAD] = (col + 1) % jmax
        _store(hy, col, sigma, y, ints, floats, vecs, mats)
        return col
    best_col, best = _best_replacement(hy, sigma, p, jmax, g, mats, vecs)
    if best > floats[T_LAMMIN]:
        _store(hy, best_col, sigma, y, ints, floats, vecs, mats)
        return best_col
    return -1


@njit(cache=True)
def stack_kernel(kind, eps, sigmas, ys, hy, ints, floats, vecs, mats, cols, lmins):
    """Push the rows of sigmas (N x P) with targets ys (N) in order; cols[n] gets each column
    (-1: not stored) and lmins[n] the stack's smallest Gram eigenvalue afterwards."""
    for n in range(sigmas.shape[0]):
        cols[n] = stack_push(kind, eps, sigmas[n], ys[n], hy, ints, floats, vecs, mats)
        lmins[n] = floats[T_LAMMIN]


@njit(cache=True)
def _solve_inplace(m, rhs, n, out):
    """Solve m x = rhs (n x n, partial pivoting); m and rhs are overwritten."""
    for k in range(n):
        piv = k
        big = abs(m[k, k])
        for i in range(k + 1, n):
            if abs(m[i, k]) > big:
                big = abs(m[i, k])
                piv = i
        if piv != k:
            for j in range(n):
                tmp = m[k, j]
                m[k, j] = m[piv, j]
                m[piv, j] = tmp
            tmp = rhs[k]
            rhs[k] = rhs[piv]
            rhs[piv] = tmp
        for i in range(k + 1, n):
            f = m[i, k] / m[k, k]
            for j in range(k, n):
                m[i, j] -= f * m[k, j]
            rhs[i] -= f * rhs[k]
    for i in range(n - 1, -1, -1):
        s = rhs[i]
        for j in range(i + 1, n):
            s -= m[i, j] * out[j]
        out[i] = s / m[i, i]


@njit(cache=True)
def run_kernel(a, v, x, reset, weight, ints, floats, vecs, mats, hy, out):
    """Run the estimator over samples a[n], v[n], x[n] (n = 0..N-1), updating the state arrays.

    MRAS + CL (Hong et al. 2021, Eqs. 21-27, corrected signs; see docs/estimator.md):

    * regression: sigma = bx x + bv v, kappa = kx x + kv v, target y = a - kappa;
    * history stack update with (sigma, y) (`stack_push`);
    * adaptive law theta' = -Gamma sigma (ztilde^T P b) - gamma Gamma (G theta - c), with
      ztilde = zhat - z, discretised semi-implicitly in the CL term:
      (I + dt gamma Gamma G) theta_next = theta + dt (-Gamma sigma ztilde^T P b + gamma Gamma c),
      which is unconditionally stable in the CL term (explicit Euler needs
      dt gamma lambda_max(Gamma G) < 2);
    * projection of theta onto the box [lo, hi];
    * observer zhat' = A zhat + b (theta^T sigma + kappa + L^T (z - zhat)), forward Euler with
      the values at t_n.

    RLS (``ints[I_METHOD] == METHOD_RLS``): recursive least squares with exponential forgetting
    on the same regression y = theta^T sigma, covariance trace bounded by floats[F_RLS_PMAX].

    Motion reset (``reset[n] != 0``, from the conditioner's move detector): the RLS covariance
    goes back to its initial value, or the exponential stack's G and c to zero, and the memory
    restarts as a window growing by one sample per sample (lambda_n = 1 - 1/(n_since + 1)) until
    it reaches the configured forgetting factor. Data from before the move no longer biases
    the fit of the new dwell. floats[T_SINCE] counts the samples since the last reset.

    Sample weights (``weight[n]``, 1 unless the conditioner's ``normalise_mode = "energy"``
    gives phase-uniform weights): the history and RLS see the equation of sample n multiplied
    by sqrt(weight[n]) (sigma and y alike), so its least-squares weight is weight[n]; the
    observer and the gradient term see the signals as they are, so their kinematic relations
    stay exact.

    A sample with any non-finite value (weight included) is skipped (counted in
    ints[S_SKIPPED]); the estimate holds. out[n, :P] is theta after sample n, out[n, P] the
    stack's minimum singular value (NaN for RLS and without a stack).
    """
    theta = vecs[V_THETA]
    p = theta.shape[0]
    method = ints[I_METHOD]
    kind = ints[I_STACK]
    dt = floats[F_DT]
    cl = floats[F_CL]
    eps = floats[F_EPS]
    kx = floats[F_KX]
    kv = floats[F_KV]
    l0 = floats[F_L0]
    l1 = floats[F_L1]
    pb0 = floats[F_PB0]
    pb1 = floats[F_PB1]
    sigma = vecs[W_SIGMA]
    aux = vecs[W_AUX]
    tnew = vecs[W_TNEW]
    cv = vecs[V_CV]
    g = mats[M_G]
    cov = mats[M_COV]
    msys = mats[M_SYS]
    for n in range(a.shape[0]):
        an = a[n]
        vn = v[n]
        xn = x[n]
        if reset[n] != 0:
            floats[T_SINCE] = 0.0
            if method == METHOD_RLS:
                c0 = floats[F_RLS_PMAX] / p
                for i in range(p):
                    for k in range(p):
                        cov[i, k] = c0 if i == k else 0.0
            elif kind == STACK_EXPONENTIAL:
                for i in range(p):
                    cv[i] = 0.0
                    for k in range(p):
                        g[i, k] = 0.0
                ints[S_COUNT] = 0
        floats[T_SINCE] += 1.0
        wn = weight[n]
        if not (math.isfinite(an) and math.isfinite(vn) and math.isfinite(xn)
                and math.isfinite(wn)):
            ints[S_SKIPPED] += 1
        else:
            for i in range(p):
                sigma[i] = vecs[R_BX, i] * xn + vecs[R_BV, i] * vn
            kap = kx * xn + kv * vn
            y = an - kap
            sw = 1.0 if wn == 1.0 else math.sqrt(wn)  # weights > 0: checked by the caller
            if method == METHOD_RLS:
                # K = C sigma / (lambda + sigma^T C sigma); C <- (C - K sigma^T C) / lambda
                lam = floats[F_RLS_LAMBDA]
                grow = 1.0 - 1.0 / (floats[T_SINCE] + 1.0)
                if grow < lam:
                    lam = grow
                if sw != 1.0:  # the weighted equation: sqrt(w) (sigma, y)
                    for i in range(p):
                        sigma[i] *= sw
                    y *= sw
                den = lam
                err = y
                for i in range(p):
                    s_i = 0.0
                    for k in range(p):
                        s_i += cov[i, k] * sigma[k]
                    aux[i] = s_i
                    den += sigma[i] * s_i
                    err -= theta[i] * sigma[i]
                for i in range(p):
                    theta[i] += aux[i] / den * err
                tr = 0.0
                for i in range(p):
                    for k in range(p):
                        cov[i, k] -= aux[i] * aux[k] / den
                    tr += cov[i, i]
                scale = 1.0 / lam
                if tr * scale > floats[F_RLS_PMAX]:
                    scale = floats[F_RLS_PMAX] / tr if tr > 0.0 else 1.0
                for i in range(p):
                    for k in range(p):
                        cov[i, k] *= scale
            else:
                if ints[S_INIT] == 0:
                    floats[T_ZHAT0] = xn
                    floats[T_ZHAT1] = vn
                    ints[S_INIT] = 1
                if kind != STACK_NONE:
                    if sw == 1.0:
                        stack_push(kind, eps, sigma, y, hy, ints, floats, vecs, mats)
                    else:  # the history stores the weighted equation; sigma is restored after
                        for i in range(p):
                            sigma[i] *= sw
                        stack_push(kind, eps, sigma, y * sw, hy, ints, floats, vecs, mats)
                        for i in range(p):
                            sigma[i] = vecs[R_BX, i] * xn + vecs[R_BV, i] * vn
                z0 = floats[T_ZHAT0]
                z1 = floats[T_ZHAT1]
                s = (z0 - xn) * pb0 + (z1 - vn) * pb1  # ztilde^T P b
                ghat = kap + l0 * (xn - z0) + l1 * (vn - z1)
                for i in range(p):
                    ghat += theta[i] * sigma[i]
                    gam = vecs[R_GAMMA, i]
                    aux[i] = theta[i] + dt * gam * (cl * cv[i] - sigma[i] * s)
                    for k in range(p):
                        msys[i, k] = dt * cl * gam * g[i, k]
                    msys[i, i] += 1.0
                if cl > 0.0 and kind != STACK_NONE:
                    if p == 1:
                        tnew[0] = aux[0] / msys[0, 0]
                    elif p == 2:
                        # Cramer's rule: M = I + dt gamma Gamma G is close to I, well conditioned.
                        det = msys[0, 0] * msys[1, 1] - msys[0, 1] * msys[1, 0]
                        tnew[0] = (aux[0] * msys[1, 1] - msys[0, 1] * aux[1]) / det
                        tnew[1] = (msys[0, 0] * aux[1] - msys[1, 0] * aux[0]) / det
                    else:
                        _solve_inplace(msys, aux, p, tnew)
                else:
                    for i in range(p):
                        tnew[i] = aux[i]
                for i in range(p):
                    theta[i] = tnew[i]
                # Forward Euler of the observer with the values at t_n (z0, z1, old theta).
                floats[T_ZHAT0] = z0 + dt * z1
                floats[T_ZHAT1] = z1 + dt * ghat
            for i in range(p):
                # Projection onto the box (a no-op for infinite bounds).
                if theta[i] < vecs[R_LO, i]:
                    theta[i] = vecs[R_LO, i]
                elif theta[i] > vecs[R_HI, i]:
                    theta[i] = vecs[R_HI, i]
        for i in range(p):
            out[n, i] = theta[i]
        if method == METHOD_RLS or kind == STACK_NONE:
            out[n, p] = np.nan
        elif ints[S_COUNT] < p:
            out[n, p] = 0.0
        else:
            out[n, p] = math.sqrt(max(floats[T_LAMMIN], 0.0))
