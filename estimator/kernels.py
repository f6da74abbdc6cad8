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

# Methods (icfg[I_METHOD]).
METHOD_MRAS = 0
METHOD_RLS = 1
# Stacks (icfg[I_STACK]).
STACK_NONE = 0
STACK_SVMAX = 1
STACK_FIFO = 2
STACK_CODES = {"none": STACK_NONE, "svmax": STACK_SVMAX, "fifo": STACK_FIFO}

# icfg: integer configuration.
I_METHOD = 0
I_STACK = 1
N_ICFG = 2
# fcfg: scalar configuration.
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
F_RLS_PMAX = 10  # bound on trace of the RLS covariance (no wind-up)
N_FCFG = 11
# pcfg rows (each of length P).
R_BX = 0        # sigma = bx * x + bv * v
R_BV = 1
R_GAMMA = 2     # diagonal of Gamma
R_LO = 3        # projection box
R_HI = 4
N_PCFG = 5
# istate: integer state.
S_COUNT = 0     # points stored in the stack
S_LAST = 1      # column of the last stored point (sigma_p of Algorithm 1)
S_HEAD = 2      # oldest column (fifo)
S_INIT = 3      # observer initialised from the first finite sample
S_SKIPPED = 4   # non-finite samples skipped
N_ISTATE = 5
# fstate: float state.
T_ZHAT0 = 0     # observer state zhat = [x, v]
T_ZHAT1 = 1
T_LAMMIN = 2    # smallest eigenvalue of the stack's Gram matrix G
N_FSTATE = 3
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
def _rebuild(h, yv, count, g, cv):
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
        for i in range(p):
            hij = h[i, j]
            cv[i] += hij * yv[j]
            for k in range(p):
                g[i, k] += hij * h[k, j]


@njit(cache=True)
def _store(h, yv, col, sigma, y, istate, fstate, g, cv, scratch, ev):
    """Write the point into column col and refresh G, c and lambda_min."""
    p = h.shape[0]
    for i in range(p):
        h[i, col] = sigma[i]
    yv[col] = y
    istate[S_LAST] = col
    _rebuild(h, yv, istate[S_COUNT], g, cv)
    if istate[S_COUNT] >= p:
        lmin, _ = _eig_extremes(g, p, scratch, ev)
        fstate[T_LAMMIN] = lmin
    else:
        fstate[T_LAMMIN] = 0.0


@njit(cache=True)
def stack_push(kind, eps, sigma, y, h, yv, g, cv, istate, fstate, wmat, wvec):
    """Offer one point (sigma, y = a - kappa) to the history stack; return its column or -1.

    Algorithm 1 of Hong et al. (2021) after Chowdhary & Johnson (2011), corrected: the point
    is considered if it is novel, ||sigma - sigma_p|| / ||sigma|| >= eps, or raises the rank
    (line 1); a zero sigma never enters. While the stack is not full it is appended. When full,
    ``svmax`` tries it in every column j (line 12: column j, not J) and keeps the replacement
    with the largest minimum singular value if that beats the current one; ``fifo`` replaces the
    oldest column, so the stack forgets.

    The minimum singular value of the P x J stack H is sqrt(lambda_min(H H^T)); replacing column
    j is the rank-2 update G - h_j h_j^T + sigma sigma^T of the P x P Gram matrix, so scoring all
    candidates costs O(J P^2) (closed-form eigenvalues for P <= 2).
    """
    p = h.shape[0]
    jmax = h.shape[1]
    count = istate[S_COUNT]
    nrm2 = 0.0
    for i in range(p):
        nrm2 += sigma[i] * sigma[i]
    if not nrm2 > 0.0:
        return -1
    accept = count == 0
    if not accept:
        last = istate[S_LAST]
        d2 = 0.0
        for i in range(p):
            d = sigma[i] - h[i, last]
            d2 += d * d
        accept = d2 >= eps * eps * nrm2
        if not accept and count < jmax:
            # rank[H, sigma] > rank(H)? (only possible while rank(H) < P)
            cand = wmat[0]
            for i in range(p):
                for k in range(p):
                    cand[i, k] = g[i, k] + sigma[i] * sigma[k]
            r_new = _rank(cand, p, wmat[1], wvec[1])
            r_old = _rank(g, p, wmat[1], wvec[1])
            accept = r_new > r_old
        elif not accept:
            # A full stack holds J >= P columns; its rank can still be < P (collinear data).
            r_old = _rank(g, p, wmat[1], wvec[1])
            if r_old < p:
                cand = wmat[0]
                for i in range(p):
                    for k in range(p):
                        cand[i, k] = g[i, k] + sigma[i] * sigma[k]
                accept = _rank(cand, p, wmat[1], wvec[1]) > r_old
    if not accept:
        return -1
    if count < jmax:
        istate[S_COUNT] = count + 1
        _store(h, yv, count, sigma, y, istate, fstate, g, cv, wmat[1], wvec[1])
        return count
    if kind == STACK_FIFO:
        col = istate[S_HEAD]
        istate[S_HEAD] = (col + 1) % jmax
        _store(h, yv, col, sigma, y, istate, fstate, g, cv, wmat[1], wvec[1])
        return col
    # svmax: score every candidate column by the smallest eigenvalue of the updated Gram matrix.
    cand = wmat[0]
    best = -np.inf
    best_col = -1
    for j in range(jmax):
        for i in range(p):
            hij = h[i, j]
            si = sigma[i]
            for k in range(p):
                cand[i, k] = g[i, k] - hij * h[k, j] + si * sigma[k]
        lmin, _ = _eig_extremes(cand, p, wmat[1], wvec[1])
        if lmin > best:
            best = lmin
            best_col = j
    if best > fstate[T_LAMMIN]:
        _store(h, yv, best_col, sigma, y, istate, fstate, g, cv, wmat[1], wvec[1])
        return best_col
    return -1


@njit(cache=True)
def stack_kernel(kind, eps, sigmas, ys, h, yv, g, cv, istate, fstate, wmat, wvec, cols, lmins):
    """Push the rows of sigmas (N x P) with targets ys (N) in order; cols[n] gets each column
    (-1: not stored) and lmins[n] the stack's smallest Gram eigenvalue afterwards."""
    for n in range(sigmas.shape[0]):
        cols[n] = stack_push(kind, eps, sigmas[n], ys[n], h, yv, g, cv, istate, fstate,
                             wmat, wvec)
        lmins[n] = fstate[T_LAMMIN]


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
def run_kernel(a, v, x, icfg, fcfg, pcfg, theta, istate, fstate, h, yv, g, cv, cov,
               wmat, wvec, theta_out, svmin_out):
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

    RLS (``icfg[I_METHOD] == METHOD_RLS``): recursive least squares with exponential forgetting
    on the same regression y = theta^T sigma, covariance trace bounded by fcfg[F_RLS_PMAX].

    A sample with any non-finite value is skipped (counted in istate[S_SKIPPED]); the estimate
    holds. theta_out[n] is theta after sample n; svmin_out[n] the stack's minimum singular value
    (NaN for RLS and without a stack).
    """
    p = theta.shape[0]
    method = icfg[I_METHOD]
    kind = icfg[I_STACK]
    dt = fcfg[F_DT]
    cl = fcfg[F_CL]
    eps = fcfg[F_EPS]
    kx = fcfg[F_KX]
    kv = fcfg[F_KV]
    l0 = fcfg[F_L0]
    l1 = fcfg[F_L1]
    pb0 = fcfg[F_PB0]
    pb1 = fcfg[F_PB1]
    sigma = wvec[0]
    aux = wvec[2]
    tnew = wvec[3]
    msys = wmat[2]
    for n in range(a.shape[0]):
        an = a[n]
        vn = v[n]
        xn = x[n]
        if not (math.isfinite(an) and math.isfinite(vn) and math.isfinite(xn)):
            istate[S_SKIPPED] += 1
        else:
            for i in range(p):
                sigma[i] = pcfg[R_BX, i] * xn + pcfg[R_BV, i] * vn
            kap = kx * xn + kv * vn
            y = an - kap
            if method == METHOD_RLS:
                # K = C sigma / (lambda + sigma^T C sigma); C <- (C - K sigma^T C) / lambda
                lam = fcfg[F_RLS_LAMBDA]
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
                if tr * scale > fcfg[F_RLS_PMAX]:
                    scale = fcfg[F_RLS_PMAX] / tr if tr > 0.0 else 1.0
                for i in range(p):
                    for k in range(p):
                        cov[i, k] *= scale
            else:
                if istate[S_INIT] == 0:
                    fstate[T_ZHAT0] = xn
                    fstate[T_ZHAT1] = vn
                    istate[S_INIT] = 1
                if kind != STACK_NONE:
                    stack_push(kind, eps, sigma, y, h, yv, g, cv, istate, fstate, wmat, wvec)
                z0 = fstate[T_ZHAT0]
                z1 = fstate[T_ZHAT1]
                s = (z0 - xn) * pb0 + (z1 - vn) * pb1  # ztilde^T P b
                ghat = kap + l0 * (xn - z0) + l1 * (vn - z1)
                for i in range(p):
                    ghat += theta[i] * sigma[i]
                    gam = pcfg[R_GAMMA, i]
                    aux[i] = theta[i] + dt * gam * (cl * cv[i] - sigma[i] * s)
                    for k in range(p):
                        msys[i, k] = dt * cl * gam * g[i, k]
                    msys[i, i] += 1.0
                if cl > 0.0 and kind != STACK_NONE:
                    _solve_inplace(msys, aux, p, tnew)
                else:
                    for i in range(p):
                        tnew[i] = aux[i]
                for i in range(p):
                    theta[i] = tnew[i]
                # Forward Euler of the observer with the values at t_n (z0, z1, old theta).
                fstate[T_ZHAT0] = z0 + dt * z1
                fstate[T_ZHAT1] = z1 + dt * ghat
            for i in range(p):
                # Projection onto the box; a NaN (cannot happen with finite input) would stay.
                if theta[i] < pcfg[R_LO, i]:
                    theta[i] = pcfg[R_LO, i]
                elif theta[i] > pcfg[R_HI, i]:
                    theta[i] = pcfg[R_HI, i]
        for i in range(p):
            theta_out[n, i] = theta[i]
        if method == METHOD_RLS or kind == STACK_NONE:
            svmin_out[n] = np.nan
        elif istate[S_COUNT] < p:
            svmin_out[n] = 0.0
        else:
            svmin_out[n] = math.sqrt(max(fstate[T_LAMMIN], 0.0))
