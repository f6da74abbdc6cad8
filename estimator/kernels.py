"""Compiled (numba) loops: the whole estimator step, and the history stack on its own.

Two kernels only, both compiled with the chain's options (`estimator.compiled.KERNEL`), to keep
compile time small:

* `run_kernel` runs the estimator over a block of samples (MRAS + CL with any stack, or RLS);
  all state lives in arrays the caller owns, so calling it on consecutive blocks gives exactly
  the same numbers as one call on the whole signal.
* `stack_kernel` pushes points into a history stack and reports where each one went (used by
  `estimator.stacks.GramStack` and the tests against the slow reference).

Nothing is allocated (the kernels compile without numba's runtime): scratch space is passed in.
Array layouts are described by the index constants below and built by `estimator.core`.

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

from estimator.compiled import KERNEL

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
I_FREQ = 3      # index of the stiffness parameter in theta (-1: stiffness is known)
I_CHANGE_HOLD = 4  # change test: consecutive samples of disagreement that count as a move
S_COUNT = 5     # points stored in the stack
S_LAST = 6      # column of the last stored point (sigma_p of Algorithm 1)
S_HEAD = 7      # oldest column (fifo)
S_INIT = 8      # observer initialised from the first finite sample
S_SKIPPED = 9   # non-finite samples skipped
S_RUN = 10      # svmax-reset: current run of inconsistent samples
S_RESETS = 11   # svmax-reset: number of resets so far
S_CHANGE_RUN = 12  # change test: current run of disagreeing samples
S_CHANGES = 13  # change test: moves found so far
N_INTS = 14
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
F_RLS_PMAX = 9  # bound on the trace of the RLS covariance (no wind-up)
F_RESET_THR = 10  # svmax-reset: relative prediction error that counts as inconsistent
F_L_MOVE = 11   # memory (samples) of the forgetting history while a move is flagged
F_L_MAX = 12    # longest memory (samples)
F_GROW = 13     # samples the memory grows per sample once the move flag drops
F_KAPPA = 14    # samples per independent residual (correlation of the band-limited signals)
F_ALPHA_RES = 15  # gain of the running mean squares of the prediction error and the target
F_PEAK_DECAY = 16  # per-sample decay of the target's running peak
F_LAM_TEST = 17  # forgetting factor of the change test's short history
F_CHANGE = 18   # relative frequency change that counts as a move (0: no change test)
F_CHANGE_GATE = 19  # ... and in standard deviations of the short fit
T_ZHAT0 = 20    # observer state zhat = [x, v]
T_ZHAT1 = 21
T_LAMMIN = 22   # smallest eigenvalue of the stack's Gram matrix G
T_MEM = 23      # current memory of the forgetting history (samples)
T_LAM = 24      # its forgetting factor 1 - 1 / T_MEM (set per sample; a fixed one for GramStack)
T_SYY = 25      # sum of the weighted targets squared, sum_j y_j^2 (with the history's weights)
T_AGE = 26      # sum_j (age of point j) sigma_jk^2: G_kk's mean age is T_AGE / G_kk
T_E2 = 27       # running mean square of the weighted one-step prediction error
T_Y2 = 28       # running mean square of the weighted target
T_Y2_PEAK = 29  # its running peak (decaying over `PEAK_MEMORY_S`)
T_EW = 30       # weight the running mean squares have gathered (1 - (1 - alpha)^n)
T_ET2 = 31      # running mean square of the change test's own prediction error
T_G2 = 32       # sum_j w_j^2 sigma_jk^2, the history's sum with its weights squared
T_U = 33        # running mean of the score u = sigma_k e (prediction error times regressor)
T_UQ = 34       # slow running mean of T_U^2
T_UU = 35       # slow running mean of u^2
T_QW = 36       # weight the slow running means have gathered
T_S2 = 37       # running mean square of the weighted frequency regressor sw sigma_k
T_V1 = 38       # the score through a one-pole at twice T_U's rate ...
T_V2 = 39       # ... and through a second one: a window as long as T_U's that rejects far more
T_VQ = 40       # slow running mean of T_V2^2
N_FLOATS = 41
#: The memory a fit restarts from at a move's end, in memories while moving: the roller's last
#: stretch and its stop are in it, and a fit over twice the moving memory starts the dwell.
MOVE_END_FACTOR = 2.0
FLOAT_STATE = slice(T_ZHAT0, N_FLOATS)
#: The target's running peak forgets over this time (s): a signal 40 dB below it is silence.
PEAK_MEMORY_S = 10.0
#: A target whose mean square is this far below its running peak carries no usable signal.
SILENT_LEVEL = 1.0e-4
#: Columns of the kernel's output per sample after theta (P columns): the stack's minimum
#: singular value, the variance of the frequency parameter, the relative residual of the fit,
#: the mean age of the data behind it (samples), and whether the change test found a move.
OUT_SVMIN, OUT_VAR, OUT_REL, OUT_AGE, OUT_CHANGE = 0, 1, 2, 3, 4
N_OUT_EXTRA = 5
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
V_CT = 11       # the change test's short history: c_t = sum_j lam_t^(n-j) sigma_j y_j
W_TT = 12
N_VECS = 13
VEC_STATE = slice(V_THETA, V_CV + 1)
# mats (P x P): state, scratch.
M_G = 0         # G = sum_j sigma_j sigma_j^T
M_COV = 1       # RLS covariance
M_CAND = 2
M_SCRATCH = 3
M_SYS = 4
M_GT = 5        # the change test's short history: G_t
N_MATS = 6
MAT_STATE = slice(M_G, M_COV + 1)
# hy ((P + 1) x J): rows 0..P-1 the stack H, row P the stored targets y_j.
# Relative tolerance on Gram eigenvalues for the rank test of Algorithm 1 (line 1): the Gram
# matrix's eigenvalues are only accurate to about 1e-16 lambda_max, so 1e-10 is far above noise.
RANK_RTOL = 1.0e-10


@njit(**KERNEL)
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


@njit(**KERNEL)
def sum_diag2(a, n):
    """Sum of squared diagonal entries of a[:n, :n]."""
    s = 0.0
    for i in range(n):
        s += a[i, i] * a[i, i]
    return s


@njit(**KERNEL, inline="always")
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


@njit(**KERNEL)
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


@njit(**KERNEL)
def _rebuild(hy, count, g, cv, floats):
    """G = sum_j h_j h_j^T, c = sum_j h_j y_j and sum_j y_j^2 from the stored columns.

    Rebuilt from the columns after each change (O(J P^2), the same order as scoring the J
    candidates) instead of rank-2 downdates, so that rounding does not accumulate over hours.
    """
    p = g.shape[0]
    for i in range(p):
        cv[i] = 0.0
        for k in range(p):
            g[i, k] = 0.0
    syy = 0.0
    for j in range(count):
        yj = hy[p, j]
        syy += yj * yj
        for i in range(p):
            hij = hy[i, j]
            cv[i] += hij * yj
            for k in range(p):
                g[i, k] += hij * hy[k, j]
    floats[T_SYY] = syy


@njit(**KERNEL)
def _store(hy, col, sigma, y, ints, floats, vecs, mats):
    """Write the point into column col and refresh G, c and lambda_min."""
    p = sigma.shape[0]
    for i in range(p):
        hy[i, col] = sigma[i]
    hy[p, col] = y
    ints[S_LAST] = col
    g = mats[M_G]
    _rebuild(hy, ints[S_COUNT], g, vecs[V_CV], floats)
    if ints[S_COUNT] >= p:
        lmin, _ = _eig_extremes(g, p, mats[M_SCRATCH], vecs[W_EV])
        floats[T_LAMMIN] = lmin
    else:
        floats[T_LAMMIN] = 0.0


@njit(**KERNEL)
def _rank_raised(g, sigma, p, mats, vecs):
    """rank(G + sigma sigma^T) > rank(G), i.e. rank[H, sigma] > rank(H)."""
    cand = mats[M_CAND]
    for i in range(p):
        for k in range(p):
            cand[i, k] = g[i, k] + sigma[i] * sigma[k]
    r_new = _rank(cand, p, mats[M_SCRATCH], vecs[W_EV])
    return r_new > _rank(g, p, mats[M_SCRATCH], vecs[W_EV])


@njit(**KERNEL)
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


@njit(**KERNEL)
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
        floats[T_SYY] = 0.0
        for i in range(p):
            vecs[V_CV, i] = 0.0
            for k in range(p):
                g[i, k] = 0.0


@njit(**KERNEL, inline="always")
def _forget_and_add(sigma, y, ints, floats, vecs, g, p):
    """The history's sums forget by lambda = floats[T_LAM] and take in the point (sigma, y):
    G <- lambda G + sigma sigma^T, c <- lambda c + sigma y, and alike the target energy and the
    data age (`T_SYY`, `T_AGE`) that the fit's statistics use."""
    lam = floats[T_LAM]
    cv = vecs[V_CV]
    k = ints[I_FREQ] if ints[I_FREQ] >= 0 else 0
    floats[T_AGE] = lam * (floats[T_AGE] + g[k, k])
    floats[T_G2] = lam * lam * floats[T_G2] + sigma[k] * sigma[k]
    for i in range(p):
        cv[i] = lam * cv[i] + sigma[i] * y
        for j in range(p):
            g[i, j] = lam * g[i, j] + sigma[i] * sigma[j]
    floats[T_SYY] = lam * floats[T_SYY] + y * y


@njit(**KERNEL, inline="always")
def _exponential_push(sigma, y, ints, floats, vecs, mats):
    """Exponentially forgetting history: G <- lambda G + sigma sigma^T, c <- lambda c + sigma y.

    No columns are stored: every sample enters (the novelty test does not apply) and the past
    fades with the forgetting factor lambda = floats[T_LAM], whether or not the signal is
    excited. The target energy and the data age (`T_SYY`, `T_AGE`) forget alike, for the fit's
    statistics. Returns 0 (the point is always taken in).
    """
    p = sigma.shape[0]
    g = mats[M_G]
    _forget_and_add(sigma, y, ints, floats, vecs, g, p)
    if ints[S_COUNT] < p:
        ints[S_COUNT] += 1
    lmin, _ = _eig_extremes(g, p, mats[M_SCRATCH], vecs[W_EV])
    floats[T_LAMMIN] = lmin
    return 0


@njit(**KERNEL)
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


@njit(**KERNEL)
def stack_kernel(kind, eps, sigmas, ys, hy, ints, floats, vecs, mats, cols, lmins):
    """Push the rows of sigmas (N x P) with targets ys (N) in order; cols[n] gets each column
    (-1: not stored) and lmins[n] the stack's smallest Gram eigenvalue afterwards."""
    for n in range(sigmas.shape[0]):
        cols[n] = stack_push(kind, eps, sigmas[n], ys[n], hy, ints, floats, vecs, mats)
        lmins[n] = floats[T_LAMMIN]


@njit(**KERNEL)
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


@njit(**KERNEL, inline="always")
def _frequency_parameter_variance(g, p, k, mats, vecs):
    """[G^-1]_kk of the symmetric P x P Gram matrix g (inf when G is singular)."""
    if p == 1:
        return 1.0 / g[0, 0] if g[0, 0] > 0.0 else np.inf
    if p == 2:
        det = g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0]
        if not det > 0.0:
            return np.inf
        return g[1 - k, 1 - k] / det
    lmin, _ = _eig_extremes(g, p, mats[M_SCRATCH], vecs[W_EV])
    if not lmin > 0.0:
        return np.inf
    m = mats[M_CAND]
    rhs = vecs[W_AUX]
    col = vecs[W_EV]
    for i in range(p):
        rhs[i] = 1.0 if i == k else 0.0
        for j in range(p):
            m[i, j] = g[i, j]
    _solve_inplace(m, rhs, p, col)
    return col[k]


@njit(**KERNEL, inline="always")
def restart_memory(floats):
    """The memory (samples) a forgetting fit restarts from at a move's end: `MOVE_END_FACTOR`
    times the memory while moving, at most the longest."""
    return min(MOVE_END_FACTOR * floats[F_L_MOVE], floats[F_L_MAX])


@njit(**KERNEL, inline="always")
def _cascade_rate(alpha):
    """Rate of each of the cascade's two one-poles: twice the period window's, so that the
    cascade is as long (`cascade_squared_weights`)."""
    return min(2.0 * alpha, 1.0)


@njit(**KERNEL, inline="always")
def cascade_squared_weights(rate):
    """Sum of the squared weights of two one-pole means of `rate` in cascade.

    The weights are h_j = b^2 (j + 1) r^j (b the rate, r = 1 - b), whose squares sum to
    b^4 (1 + r^2) / (1 - r^2)^3; for a small rate about b / 4, as a single one-pole of half
    the rate (b / (2 (2 - b / 2)) ~ b / 4).
    """
    r2 = (1.0 - rate) ** 2
    return rate**4 * (1.0 + r2) / (1.0 - r2) ** 3


@njit(**KERNEL, inline="always")
def _forgets(ints):
    """Whether the fit forgets with the memory floats[T_MEM] (RLS, the exponential history)."""
    return ints[I_METHOD] == METHOD_RLS or ints[I_STACK] == STACK_EXPONENTIAL


@njit(**KERNEL, inline="always")
def _score_correlation(floats, fit_rate):
    """Samples per independent equation, as the frequency parameter sees them.

    The fit's error is G^-1 sum_j w_j sigma_j e_j, so its variance is set by the long-run
    variance S_u of the score u = sigma_k e (the sum of its autocovariances over all lags),
    that is by the residual's spectrum near the regressors' own frequency, not by the
    residual's total power: residuals away from the first mode (the band's edges, leaking
    higher modes) add to e^2 but little to the fit's scatter (the long-run variance of Newey
    and West 1987, here from exponential windows). A running mean U of u over alpha^-1
    samples (a period of the lowest first mode) has E[U^2] = S_u alpha / (2 - alpha), so
    S_u / E[u^2] follows from slow running means of U^2 and u^2 over the fit's memory. The
    ratio does not depend on the signal's level, so u enters divided by the running RMS of the
    regressor and of the residual (over the period): otherwise, as a ringing decays, the slow
    means would weigh its loud start (a move, a jolt) over what the fit sees now.

    A one-pole window of rate a passes a score component at omega (rad/sample, omega >> a)
    with the weight 2 a / omega^2 relative to its weight at zero, and the fit's exponential
    memory of rate 1 - lambda passes it with 2 (1 - lambda) / omega^2: a residual away from
    the mode (mode 2's leak, a tone) counts in the period's window for a M times its share of
    the fit's scatter (M the fit's memory). A cascade of two one-poles at rate 2 a is as
    long (the same sum of squared weights, to 1 % at a period of 67 samples) and passes it
    with 32 a^3 / omega^4, 16 a^2 / omega^2 of the one-pole's. The two ratios, rho_1 from
    the one-pole and rho_2 from the cascade, thus differ by the leak, which enters with the
    fit's own share of it, min((1 - lambda) / a, 1):
    rho = rho_2 + share (rho_1 - rho_2) (rho_1 for a memory as short as the window, or a stack
    without forgetting). Until the running means have gathered half their weight, the
    band-limited bound F_KAPPA (a residual spread evenly over the band) stands in.
    """
    if floats[T_QW] < 0.5 or not floats[T_UU] > 0.0:
        return floats[F_KAPPA]
    alpha = floats[F_ALPHA_RES]
    one_pole = (2.0 - alpha) / alpha * floats[T_UQ] / floats[T_UU]
    two_pole = floats[T_VQ] / (cascade_squared_weights(_cascade_rate(alpha)) * floats[T_UU])
    share = min(fit_rate / alpha, 1.0)
    return two_pole + share * (one_pole - two_pole)


@njit(**KERNEL, inline="always")
def _fit_statistics(theta, ints, floats, vecs, mats, res, p):
    """The fit's statistics after a sample: res[P+1:P+4] = variance of the frequency
    parameter, relative residual and mean data age (samples); NaN where undefined.

    The variance's residual is the recent one-step prediction error e_n = y_n -
    theta_(n-1)^T sigma_n of the weighted equations (out of sample, so a change of the system
    shows in it at once, and old, down-weighted data in the history do not), as a running mean
    square s^2 over about a period of the lowest first mode (`T_E2`). The variance of theta_k
    is ``rho s^2 [G^-1]_kk G2_kk / G_kk``: weighted least squares, s^2 G^-1 G2 G^-1 (equal to
    this for one parameter, and for several where G2 is proportional to G, a steady signal),
    with G the history's Gram matrix and G2 the same sum with the weights squared (G2_kk / G_kk is
    1 / (1 + lambda) for a steady signal: a memory of L samples holds about 2 L equations'
    worth, not L; 1 for a stack of equal weights) and ``rho`` samples per independent
    equation (`_score_correlation`); infinite until the running mean square has gathered half
    its weight (the first half period).

    The relative residual is the history's own, ``SSE / sum_j y_j^2`` with
    ``SSE = sum_j y_j^2 - 2 theta^T c + theta^T G theta``: how much of the data behind the
    estimate the single-DOF model leaves unexplained (a free ringing well under 1 %, a forced
    response during a move a few %, band-limited noise 70-97 %); infinite when the target's
    running mean square has fallen `SILENT_LEVEL` below its running peak (exact zeros, a dead
    channel).
    """
    g = mats[M_G]
    cv = vecs[V_CV]
    syy = floats[T_SYY]
    k = ints[I_FREQ]
    var = np.nan
    rel = np.nan
    age = np.nan
    y2 = floats[T_Y2]
    if not (y2 > SILENT_LEVEL * floats[T_Y2_PEAK] and y2 > 0.0):
        rel = np.inf  # exact zeros, a dead channel: nothing to fit
    elif syy > 0.0:
        sse = syy
        for i in range(p):
            sse -= 2.0 * theta[i] * cv[i]
            for j in range(p):
                sse += theta[i] * g[i, j] * theta[j]
        rel = max(sse, 0.0) / syy
    if k >= 0:
        forgetting = _forgets(ints)
        fit_rate = 1.0 - floats[T_LAM] if forgetting else floats[F_ALPHA_RES]
        if floats[T_EW] >= 0.5:  # the residual's mean square has seen half its time constant
            e2 = floats[T_E2] / floats[T_EW]  # bias-corrected from its start at zero
            var = _score_correlation(floats, fit_rate) * e2 * _frequency_parameter_variance(
                g, p, k, mats, vecs)
        else:
            var = np.inf
        if forgetting and g[k, k] > 0.0:
            age = floats[T_AGE] / g[k, k]
            var *= floats[T_G2] / g[k, k]
    res[p + OUT_VAR] = var
    res[p + OUT_REL] = rel
    res[p + OUT_AGE] = age


@njit(**KERNEL, inline="always")
def _prediction_error(sigma, y, sw, theta, ints, floats, p):
    """Update the running mean squares of the weighted prediction error and target, and the
    running means behind the score's long-run variance (`_score_correlation`)."""
    e = y
    for i in range(p):
        e -= theta[i] * sigma[i]
    e *= sw
    yw = y * sw
    alpha = floats[F_ALPHA_RES]
    floats[T_E2] += alpha * (e * e - floats[T_E2])
    floats[T_EW] += alpha * (1.0 - floats[T_EW])
    k = ints[I_FREQ]
    if k >= 0:
        s = sigma[k] * sw
        floats[T_S2] += alpha * (s * s - floats[T_S2])
        # the running RMS of the regressor and of the residual, bias-corrected from their start
        # at zero by the weight they have gathered (T_EW)
        level = math.sqrt(floats[T_S2]) * math.sqrt(floats[T_E2]) / floats[T_EW]
        u = s * e / level if level > 0.0 else 0.0
        floats[T_U] += alpha * (u - floats[T_U])
        # the slow means weigh the score as the fit weighs its equations (over its present
        # memory, at least two windows), so a move the fit has forgotten is forgotten here too
        slow = 1.0 / max(floats[T_MEM], 2.0 / alpha) if _forgets(ints) else 1.0 / floats[F_L_MAX]
        # each window's mean square enters bias-corrected from its start at zero: a one-pole
        # mean of rate a after n samples holds 1 - (1 - a)^(2n) of its steady variance. The
        # cascade gathers its own later (0.35 of it after half a window, 0.77 after one,
        # against 0.64 and 0.87), so its ratio starts low: about 5 % on rho when the slow
        # means first count, 2 % after six windows (only at the recording's start)
        start = 1.0 - (1.0 - floats[T_EW]) ** 2
        floats[T_UQ] += slow * (floats[T_U] * floats[T_U] / start - floats[T_UQ])
        rate = _cascade_rate(alpha)
        floats[T_V1] += rate * (u - floats[T_V1])
        floats[T_V2] += rate * (floats[T_V1] - floats[T_V2])
        floats[T_VQ] += slow * (floats[T_V2] * floats[T_V2] / start - floats[T_VQ])
        floats[T_UU] += slow * (u * u - floats[T_UU])
        floats[T_QW] += slow * (1.0 - floats[T_QW])
    floats[T_Y2] += alpha * (yw * yw - floats[T_Y2])
    peak = floats[T_Y2_PEAK] * floats[F_PEAK_DECAY]
    floats[T_Y2_PEAK] = floats[T_Y2] if floats[T_Y2] > peak else peak


@njit(**KERNEL, inline="always")
def _rls_step(sigma, y, theta, ints, floats, vecs, mats, p):
    """One recursive-least-squares update with forgetting factor floats[T_LAM].

    K = C sigma / (lambda + sigma^T C sigma); C <- (C - K sigma^T C) / lambda, with the trace
    of C bounded by F_RLS_PMAX (no wind-up while the signal is not excited). The history's
    sums (G, c, target energy, count, age) are kept alongside, with the same forgetting, for
    the fit's statistics.
    """
    lam = floats[T_LAM]
    cov = mats[M_COV]
    aux = vecs[W_AUX]
    den = lam
    err = y
    for i in range(p):
        s_i = 0.0
        for j in range(p):
            s_i += cov[i, j] * sigma[j]
        aux[i] = s_i
        den += sigma[i] * s_i
        err -= theta[i] * sigma[i]
    for i in range(p):
        theta[i] += aux[i] / den * err
    tr = 0.0
    for i in range(p):
        for j in range(p):
            cov[i, j] -= aux[i] * aux[j] / den
        tr += cov[i, i]
    scale = 1.0 / lam
    if tr * scale > floats[F_RLS_PMAX]:
        scale = floats[F_RLS_PMAX] / tr if tr > 0.0 else 1.0
    for i in range(p):
        for j in range(p):
            cov[i, j] *= scale
    _forget_and_add(sigma, y, ints, floats, vecs, mats[M_G], p)


@njit(**KERNEL, inline="always")
def _solve_small(g, c, p, k, mats, vecs):
    """Entry k of G^-1 c for the symmetric P x P g (NaN when G is singular)."""
    if p == 1:
        return c[0] / g[0, 0] if g[0, 0] > 0.0 else np.nan
    if p == 2:
        det = g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0]
        if not det > 0.0:
            return np.nan
        if k == 0:
            return (c[0] * g[1, 1] - g[0, 1] * c[1]) / det
        return (g[0, 0] * c[1] - g[1, 0] * c[0]) / det
    m = mats[M_CAND]
    rhs = vecs[W_AUX]
    out = vecs[W_TT]
    for i in range(p):
        rhs[i] = c[i]
        for j in range(p):
            m[i, j] = g[i, j]
    _solve_inplace(m, rhs, p, out)
    return out[k]


@njit(**KERNEL, inline="always")
def _change_test(sigma, y, sw, theta, ints, floats, vecs, mats, p):
    """Whether the latest data say the system has changed though no move was flagged.

    A short forgetting history (about two periods of the lowest first mode, F_LAM_TEST) gives
    its own fit theta_t of the frequency parameter. When the relative frequency difference
    |theta_t - theta| / (2 theta) exceeds both F_CHANGE (what counts as a move: the frequency
    change of a small part of the roller's travel, derived from the map) and F_CHANGE_GATE times
    the short fit's own standard deviation, for I_CHANGE_HOLD samples in a row, the roller has
    moved without jolting the beam enough for the move detector: the memory then shortens as
    at a flagged move, so the estimate is not averaged over the old and the new position.
    """
    k = ints[I_FREQ]
    gt = mats[M_GT]
    ct = vecs[V_CT]
    lam = floats[F_LAM_TEST]
    # the short fit's prediction error before it takes the sample in
    th_prev = _solve_small(gt, ct, p, k, mats, vecs) if k >= 0 else np.nan
    if math.isfinite(th_prev):
        e = y
        for i in range(p):
            e -= (th_prev if i == k else theta[i]) * sigma[i]
        e *= sw
        floats[T_ET2] += floats[F_ALPHA_RES] * (e * e - floats[T_ET2])
    for i in range(p):
        ws = sigma[i] * sw
        ct[i] = lam * ct[i] + ws * y * sw
        for j in range(p):
            gt[i, j] = lam * gt[i, j] + ws * sigma[j] * sw
    if k < 0 or floats[F_CHANGE] <= 0.0 or floats[T_EW] < 0.5 or not theta[k] > 0.0:
        ints[S_CHANGE_RUN] = 0
        return False
    th_t = _solve_small(gt, ct, p, k, mats, vecs)
    if not math.isfinite(th_t):
        ints[S_CHANGE_RUN] = 0
        return False
    rel = 0.5 * abs(th_t - theta[k]) / theta[k]
    # the gate's variance is the band's bound with the short history's weights counted once:
    # about 1.4 times the fit's own sigma, so its 3 sigma are about 4, and noise in a dwell
    # does not restart the memory
    var_t = floats[F_KAPPA] * floats[T_ET2] / floats[T_EW] * _frequency_parameter_variance(
        gt, p, k, mats, vecs)
    std_rel = 0.5 * math.sqrt(max(var_t, 0.0)) / theta[k]
    if rel > floats[F_CHANGE] and rel > floats[F_CHANGE_GATE] * std_rel:
        ints[S_CHANGE_RUN] += 1
    else:
        ints[S_CHANGE_RUN] = 0
    if ints[S_CHANGE_RUN] >= ints[I_CHANGE_HOLD]:
        ints[S_CHANGE_RUN] = 0
        ints[S_CHANGES] += 1
        return True
    return False


@njit(**KERNEL)
def estimator_step(an, vn, xn, moving, wn, ints, floats, vecs, mats, hy, res):
    """One sample through the estimator, updating the state arrays; res gets its outputs.

    MRAS + CL (Hong et al. 2021, Eqs. 21-27, corrected signs; see docs/theory/estimator.md):

    * regression: sigma = bx x + bv v, kappa = kx x + kv v, target y = a - kappa;
    * history update with (sigma, y) (`stack_push`, or the forgetting history inline);
    * adaptive law theta' = -Gamma sigma (ztilde^T P b) - gamma Gamma (G theta - c), with
      ztilde = zhat - z, discretised semi-implicitly in the CL term:
      (I + dt gamma Gamma G) theta_next = theta + dt (-Gamma sigma ztilde^T P b + gamma Gamma c),
      which is unconditionally stable in the CL term (explicit Euler needs
      dt gamma lambda_max(Gamma G) < 2);
    * projection of theta onto the box [lo, hi];
    * observer zhat' = A zhat + b (theta^T sigma + kappa + L^T (z - zhat)), forward Euler with
      the values at t_n.

    RLS (``ints[I_METHOD] == METHOD_RLS``): recursive least squares with forgetting on the same
    regression y = theta^T sigma (`_rls_step`).

    Memory of the forgetting history and of RLS (floats[T_MEM], samples): while ``moving``
    (the conditioner's move flag) it is F_L_MOVE, so that the fit follows the roller; once the
    flag drops (or the change test finds a move) it restarts from `MOVE_END_FACTOR` times that
    and grows by F_GROW samples per sample up to F_L_MAX. With F_GROW = 1/2 the memory is half
    the time since the roller stopped: the fit averages the second half of the dwell and
    forgets the move's transient as fast as the dwell ages (tail averaging, Polyak & Juditsky
    1992). The forgetting factor is lambda = 1 - 1 / T_MEM.

    Sample weights (``wn``): the history and RLS see the equation multiplied by sqrt(wn)
    (sigma and y alike), so its least-squares weight is wn; the observer and the gradient term
    see the signals as they are, so their kinematic relations stay exact.

    A sample with any non-finite value (weight included) is skipped (counted in
    ints[S_SKIPPED]); the estimate holds and the history neither forgets nor learns. res[:P] is
    theta after the sample, res[P] the stack's minimum singular value (NaN for RLS and without
    a stack), res[P+1:P+4] the fit's statistics (`_fit_statistics`).
    """
    theta = vecs[V_THETA]
    p = theta.shape[0]
    method = ints[I_METHOD]
    kind = ints[I_STACK]
    sigma = vecs[W_SIGMA]
    finite = (math.isfinite(an) and math.isfinite(vn) and math.isfinite(xn)
              and math.isfinite(wn))
    changed = False
    if finite:
        for i in range(p):
            sigma[i] = vecs[R_BX, i] * xn + vecs[R_BV, i] * vn
        kap = floats[F_KX] * xn + floats[F_KV] * vn
        y = an - kap
        sw = 1.0 if wn == 1.0 else math.sqrt(wn)  # weights > 0: checked by the caller
        if not moving:
            changed = _change_test(sigma, y, sw, theta, ints, floats, vecs, mats, p)
        else:
            _change_test(sigma, y, sw, theta, ints, floats, vecs, mats, p)
            ints[S_CHANGE_RUN] = 0
    restart = restart_memory(floats)
    if moving:
        floats[T_MEM] = floats[F_L_MOVE]
    elif changed:
        floats[T_MEM] = restart
    else:
        mem = max(floats[T_MEM], restart) + floats[F_GROW]
        floats[T_MEM] = mem if mem < floats[F_L_MAX] else floats[F_L_MAX]
    floats[T_LAM] = 1.0 - 1.0 / floats[T_MEM]
    if not finite:
        ints[S_SKIPPED] += 1
    else:
        _prediction_error(sigma, y, sw, theta, ints, floats, p)
        if method == METHOD_RLS:
            if sw != 1.0:  # the weighted equation: sqrt(w) (sigma, y)
                for i in range(p):
                    sigma[i] *= sw
                y *= sw
            _rls_step(sigma, y, theta, ints, floats, vecs, mats, p)
        else:
            _mras_step(sigma, y, sw, xn, vn, kap, theta, ints, floats, vecs, mats, hy, p, kind)
        for i in range(p):
            # Projection onto the box (a no-op for infinite bounds).
            if theta[i] < vecs[R_LO, i]:
                theta[i] = vecs[R_LO, i]
            elif theta[i] > vecs[R_HI, i]:
                theta[i] = vecs[R_HI, i]
    for i in range(p):
        res[i] = theta[i]
    if method == METHOD_RLS or kind == STACK_NONE:
        res[p] = np.nan
    elif ints[S_COUNT] < p:
        res[p] = 0.0
    else:
        res[p] = math.sqrt(max(floats[T_LAMMIN], 0.0))
    _fit_statistics(theta, ints, floats, vecs, mats, res, p)
    res[p + OUT_CHANGE] = 1.0 if changed else 0.0
    if not finite:
        res[p + OUT_REL] = np.nan  # a missing sample gives no usable signal


@njit(**KERNEL, inline="always")
def _mras_step(sigma, y, sw, xn, vn, kap, theta, ints, floats, vecs, mats, hy, p, kind):
    """The MRAS observer and the CL adaptive law for one sample (see `estimator_step`)."""
    dt = floats[F_DT]
    cl = floats[F_CL]
    aux = vecs[W_AUX]
    tnew = vecs[W_TNEW]
    cv = vecs[V_CV]
    g = mats[M_G]
    msys = mats[M_SYS]
    if ints[S_INIT] == 0:
        floats[T_ZHAT0] = xn
        floats[T_ZHAT1] = vn
        ints[S_INIT] = 1
    if kind != STACK_NONE:
        if sw != 1.0:  # the history stores the weighted equation; sigma is restored after
            for i in range(p):
                sigma[i] *= sw
            y_w = y * sw
        else:
            y_w = y
        if kind == STACK_EXPONENTIAL:
            _exponential_push(sigma, y_w, ints, floats, vecs, mats)
        else:
            stack_push(kind, floats[F_EPS], sigma, y_w, hy, ints, floats, vecs, mats)
        if sw != 1.0:
            for i in range(p):
                sigma[i] = vecs[R_BX, i] * xn + vecs[R_BV, i] * vn
    z0 = floats[T_ZHAT0]
    z1 = floats[T_ZHAT1]
    s = (z0 - xn) * floats[F_PB0] + (z1 - vn) * floats[F_PB1]  # ztilde^T P b
    ghat = kap + floats[F_L0] * (xn - z0) + floats[F_L1] * (vn - z1)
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


@njit(**KERNEL)
def run_kernel(a, v, x, moving, weight, ints, floats, vecs, mats, hy, out):
    """Run `estimator_step` over samples n = 0..N-1; out[n] gets the outputs of sample n."""
    for n in range(a.shape[0]):
        estimator_step(a[n], v[n], x[n], moving[n] != 0, weight[n], ints, floats, vecs, mats,
                       hy, out[n])
