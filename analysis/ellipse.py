"""Differential phase of a gradiometer from its ellipse of (P_dw, P_up) shots.

Model of one shot (x = lower output P_dw, y = upper output P_up, both normalized populations):

    x = A_x + B_x cos(phi_c)            + n_x
    y = A_y + B_y cos(phi_c + Phi)      + n_y,      phi_c ~ U[0, 2 pi),  n ~ N(0, sigma^2)

phi_c is the common-mode phase (retro-mirror vibrations), Phi = phi_up - phi_dw the differential
phase, B = contrast / 2. Eliminating phi_c gives the conic (Foster et al., Opt. Lett. 27, 951, 2002)

    ((x - A_x)/B_x)^2 + ((y - A_y)/B_y)^2 - 2 cos(Phi) (x - A_x)(y - A_y)/(B_x B_y) = sin^2(Phi).

Sign convention: the conic is invariant under Phi -> -Phi (with phi_c -> -phi_c), so the points
determine Phi only in [0, pi]. The sign must come from the setup, e.g. the magnetic phase
Phi_B ~ +pi/2 put on the upper cloud: ``phase_sign=+1`` returns Phi in [0, pi], ``-1`` in [-pi, 0].

Estimators (``fit_ellipse(method=...)``):
- "direct": Halir & Flusser (1998) numerically stable version of the ellipse-specific algebraic
  fit of Fitzgibbon, Pilu & Fisher (1999). Fast, biased when the ellipse is thin (Phi near 0, pi).
- "geometric": maximum likelihood with one angle t_i per point (orthogonal-distance fit) by
  variable projection: exact closest points, Levenberg-Marquardt on the 5 ellipse parameters,
  started from "direct".
- "bayesian": phi_c marginalized on a grid (Stockton, Wu & Kasevich, PRA 76, 033613, 2007):
  marginal maximum likelihood of (A, B, Phi, sigma) by Newton steps with the observed (Louis)
  information, started from "geometric", then the posterior of Phi on a grid over [0, pi]
  (uniform prior) with the nuisances at their estimates; posterior mean and std.
The whole derivation, the Cramer-Rao expression and the bias study are in docs/ellipse.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.fft import next_fast_len

Array = NDArray[np.float64]
Method = Literal["direct", "geometric", "bayesian"]
METHODS: tuple[Method, ...] = ("direct", "geometric", "bayesian")
MIN_POINTS = 6
PHI_GRID_MAX = 2**14
MAX_NOISE_REL = 0.3  # sigma / B above which the points are a blob, not an ellipse


@dataclass(frozen=True)
class EllipseFit:
    """Result of ``fit_ellipse``. Offsets, amplitudes and noise are in the units of x and y.

    phi_rad: phase_sign * Phi, Phi in [0, pi]; phi_std_rad its standard uncertainty.
    noise_std: sigma per output, sqrt(sum_i d_i^2 / (N - 5)) from the orthogonal distances d_i
    ("direct", "geometric"), the marginal ML estimate ("bayesian").
    residual_rms: rms orthogonal distance to the ellipse ("bayesian": of its geometric start).
    condition_number: of the parameter correlation matrix (the 5x5, or 6x6 for "bayesian",
    information matrix scaled to unit diagonal); large when the parameters are degenerate.
    iterations: Levenberg-Marquardt steps ("geometric"), plus marginal-likelihood steps
    ("bayesian").
    """

    phi_rad: float
    phi_std_rad: float
    center_x: float
    center_y: float
    amplitude_x: float
    amplitude_y: float
    noise_std: float
    n_points: int
    residual_rms: float
    method: str
    success: bool
    message: str
    iterations: int = 0
    condition_number: float = float("nan")


class _DegenerateError(Exception):
    """The data do not define an ellipse; the message says why."""


def simulate_ellipse(
    phi_rad: float,
    n_points: int,
    noise_std: float,
    rng: np.random.Generator,
    amplitude: float | tuple[float, float] = 0.25,
    offset: float | tuple[float, float] = 0.5,
) -> tuple[Array, Array]:
    """Shots (x = P_dw, y = P_up) of the model in the module docstring.

    amplitude, offset: B and A, one value for both outputs or (x, y). noise_std: sigma of the
    Gaussian noise added to each output. Every draw goes through ``rng``.
    """
    b_x, b_y = np.broadcast_to(np.asarray(amplitude, dtype=float), (2,))
    a_x, a_y = np.broadcast_to(np.asarray(offset, dtype=float), (2,))
    phi_c = rng.uniform(0.0, 2.0 * np.pi, n_points)
    noise = rng.normal(0.0, noise_std, (2, n_points))
    return a_x + b_x * np.cos(phi_c) + noise[0], a_y + b_y * np.cos(phi_c + phi_rad) + noise[1]


def conic_to_ellipse(conic: ArrayLike) -> tuple[float, float, float, float, float]:
    """(A_x, A_y, B_x, B_y, Phi in [0, pi]) of a x^2 + b xy + c y^2 + d x + e y + f = 0.

    With Delta = 4ac - b^2 > 0: centre (A_x, A_y) = ((be - 2cd), (bd - 2ae)) / Delta,
    f0 = f + (d A_x + e A_y)/2 (the value at the centre), and, matching the conic of the module
    docstring up to a factor k = -4 a c f0 / Delta:
        cos Phi = -b / (2 sqrt(ac)),   B_x = sqrt(k / a),   B_y = sqrt(k / c).
    Raises _DegenerateError for a hyperbola, parabola or imaginary ellipse.
    """
    a, b, c, d, e, f = np.asarray(conic, dtype=float)
    if a < 0:
        a, b, c, d, e, f = -a, -b, -c, -d, -e, -f
    delta = 4.0 * a * c - b * b
    if not delta > 0.0:
        raise _DegenerateError("the best conic is not an ellipse (4ac - b^2 <= 0)")
    a_x = (b * e - 2.0 * c * d) / delta
    a_y = (b * d - 2.0 * a * e) / delta
    f0 = f + 0.5 * (d * a_x + e * a_y)
    if not f0 < 0.0:
        raise _DegenerateError("the best conic is an imaginary or point ellipse")
    k = -4.0 * a * c * f0 / delta
    cos_phi = float(np.clip(-b / (2.0 * np.sqrt(a * c)), -1.0, 1.0))
    return a_x, a_y, float(np.sqrt(k / a)), float(np.sqrt(k / c)), float(np.arccos(cos_phi))


def _direct_conic(u: Array, v: Array) -> Array:
    """Halir & Flusser (1998): minimize |D theta|^2 subject to 4ac - b^2 = 1.

    D = [D1 | D2], D1 = (x^2, xy, y^2), D2 = (x, y, 1). The linear part is eliminated,
    theta2 = T theta1 with T = -S3^-1 S2^T, and theta1 is the eigenvector of
    C1^-1 (S1 + S2 T), C1 = [[0, 0, 2], [0, -1, 0], [2, 0, 0]], with 4ac - b^2 > 0.
    """
    d1 = np.column_stack([u * u, u * v, v * v])
    d2 = np.column_stack([u, v, np.ones_like(u)])
    s3 = d2.T @ d2
    if np.linalg.cond(s3) > 1e10:
        raise _DegenerateError("the points are collinear (no ellipse through them)")
    s2 = d1.T @ d2
    t = -np.linalg.solve(s3, s2.T)
    m = d1.T @ d1 + s2 @ t
    reduced = np.vstack([m[2] / 2.0, -m[1], m[0] / 2.0])
    _, vecs = np.linalg.eig(reduced)
    vecs = np.real(vecs)
    elliptic = 4.0 * vecs[0] * vecs[2] - vecs[1] ** 2 > 0.0
    if np.count_nonzero(elliptic) != 1:
        raise _DegenerateError("no unique ellipse-specific solution (degenerate point set)")
    theta1 = vecs[:, elliptic][:, 0]
    return np.concatenate([theta1, t @ theta1])


def _closest_angles(u: Array, v: Array, p: Array, n_newton: int = 8) -> Array:
    """Angle t_i of the point of x = B_x cos t, y = B_y cos(t + Phi) nearest to (u_i, v_i).

    (u, v) are relative to the centre, p = (A_x, A_y, B_x, B_y, Phi). A 64-point scan in t
    followed by Newton steps on d/dt |r|^2 = 0 (gradient steps where the curvature is negative).
    """
    _, _, b_x, b_y, phi = p
    grid = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    dist = (u[:, None] - b_x * np.cos(grid)) ** 2 + (v[:, None] - b_y * np.cos(grid + phi)) ** 2
    t = grid[np.argmin(dist, axis=1)]
    for _ in range(n_newton):
        rx, ry = u - b_x * np.cos(t), v - b_y * np.cos(t + phi)
        sx, sy = np.sin(t), np.sin(t + phi)
        grad = rx * b_x * sx + ry * b_y * sy
        curv = (b_x * sx) ** 2 + (b_y * sy) ** 2 + rx * b_x * np.cos(t) + ry * b_y * np.cos(t + phi)
        t = t - grad / np.where(curv > 0.0, curv, (b_x * sx) ** 2 + (b_y * sy) ** 2 + 1e-30)
    return t


def _residuals_jacobians(x: Array, y: Array, p: Array, t: Array) -> tuple[Array, Array, Array]:
    """Residuals r_i (N, 2), Jacobian in p (N, 2, 5) and in t_i (N, 2) of the geometric model.

    r_x = x - A_x - B_x cos t,  r_y = y - A_y - B_y cos(t + Phi),  p = (A_x, A_y, B_x, B_y, Phi).
    """
    a_x, a_y, b_x, b_y, phi = p
    c, s = np.cos(t), np.sin(t)
    cp, sp = np.cos(t + phi), np.sin(t + phi)
    r = np.column_stack([x - a_x - b_x * c, y - a_y - b_y * cp])
    jp = np.zeros((x.size, 2, 5))
    jp[:, 0, 0] = -1.0
    jp[:, 0, 2] = -c
    jp[:, 1, 1] = -1.0
    jp[:, 1, 3] = -cp
    jp[:, 1, 4] = b_y * sp
    jt = np.column_stack([b_x * s, b_y * sp])
    return r, jp, jt


def _reduced_normal(jp: Array, jt: Array, damping: float = 0.0) -> tuple[Array, Array, Array]:
    """Blocks of J^T J for the parameters p and the per-point angles t_i, t_i eliminated.

    U = sum J_i^T J_i, W_i = J_i^T j_i, V_i = j_i^T j_i; with Marquardt damping lambda on the
    diagonals, the Schur complement S = U - sum W_i W_i^T / V_i is the information on p with the
    t_i marginalized (times sigma^2). Returns (S, W, V).
    """
    u_mat = np.einsum("nki,nkj->ij", jp, jp)
    w = np.einsum("nki,nk->ni", jp, jt)
    v = np.einsum("nk,nk->n", jt, jt)
    u_mat = u_mat + damping * np.diag(np.diag(u_mat))
    v = v * (1.0 + damping) + 1e-300
    return u_mat - np.einsum("ni,nj->ij", w, w / v[:, None]), w, v


def _correlation_condition(info: Array) -> float:
    scale = 1.0 / np.sqrt(np.abs(np.diag(info)))
    return float(np.linalg.cond(info * np.outer(scale, scale)))


def _canonical(p: Array, t: Array) -> tuple[Array, Array]:
    """The same ellipse with B_x, B_y > 0 and Phi in [0, pi] (t shifted/reflected to match)."""
    p = p.copy()
    if p[2] < 0:  # B_x -> -B_x, t -> t + pi, Phi -> Phi - pi
        p[2], t, p[4] = -p[2], t + np.pi, p[4] - np.pi
    if p[3] < 0:  # B_y -> -B_y, Phi -> Phi + pi
        p[3], p[4] = -p[3], p[4] + np.pi
    p[4] = np.angle(np.exp(1j * p[4]))
    if p[4] < 0:  # Phi -> -Phi with t -> -t
        p[4], t = -p[4], -t
    return p, t


def _direct(x: Array, y: Array) -> Array:
    """Direct fit on data centred and scaled per axis (Phi is invariant under that map)."""
    mx, my, sx, sy = x.mean(), y.mean(), x.std(), y.std()
    if not (sx > 0.0 and sy > 0.0):
        raise _DegenerateError("one output is constant: the points are collinear")
    a_x, a_y, b_x, b_y, phi = conic_to_ellipse(_direct_conic((x - mx) / sx, (y - my) / sy))
    return np.array([mx + sx * a_x, my + sy * a_y, sx * b_x, sy * b_y, phi])


def _geometric(x: Array, y: Array, p: Array, max_iter: int) -> tuple[Array, Array, int]:
    """Minimize sum_i |r_i|^2 over p and all t_i by variable projection (Ahn, Rauh & Warnecke,
    Pattern Recognit. 34, 2283, 2001): the t_i are solved exactly (closest points) for every
    trial p, and p takes Levenberg-Marquardt steps (S + lambda diag S) dp = -g with the reduced
    normal matrix S (t_i eliminated) and g = sum J_i^T r_i (exact, since d|r_i|^2/dt_i = 0).
    Converged when dp^T S dp < 1e-6 sigma^2 (a step below 1e-3 standard deviations) or the step
    is below 1e-12 (relative). For thin ellipses with noise near the minor axis the cost has kinks
    (closest points jump between branches) and the steps are small and many. Returns
    (p, t, iterations); raises _DegenerateError otherwise."""
    t = _closest_angles(x - p[0], y - p[1], p)
    r, jp, jt = _residuals_jacobians(x, y, p, t)
    cost = float(np.sum(r * r))
    damping = 1e-3
    for it in range(1, max_iter + 1):
        g = np.einsum("nki,nk->i", jp, r)
        s, _, _ = _reduced_normal(jp, jt)
        dp = np.linalg.solve(s + damping * np.diag(np.diag(s)), -g)
        small_step = max(np.max(np.abs(dp[:4])) / np.max(np.abs(p[2:4])), abs(dp[4])) < 1e-12
        if small_step or dp @ s @ dp < 1e-6 * cost / max(x.size - 5, 1):
            return p, t, it
        p_new = p + dp
        t_new = _closest_angles(x - p_new[0], y - p_new[1], p_new)
        r_new, jp_new, jt_new = _residuals_jacobians(x, y, p_new, t_new)
        cost_new = float(np.sum(r_new * r_new))
        if cost_new <= cost:
            p, t, r, jp, jt, cost = p_new, t_new, r_new, jp_new, jt_new, cost_new
            damping = max(damping / 10.0, 1e-9)
        else:
            damping *= 10.0
            if damping > 1e9:  # no descent left: converged to round-off
                return p, t, it
    raise _DegenerateError(f"the geometric fit did not converge in {max_iter} iterations")


def _phi_grid_size(noise_std: float, amplitude: float, n_min: int) -> int:
    """Grid size M in phi_c: spacing <= sigma / (1.5 B), the narrowest per-point likelihood width
    in phi_c, so that the grid sum equals the integral to ~exp(-pi^2 1.5^2 / 2) ~ 1e-5. An even
    FFT-friendly size between n_min and PHI_GRID_MAX."""
    needed = np.clip(3.0 * np.pi * amplitude / noise_std, n_min, PHI_GRID_MAX)
    return 2 * next_fast_len(int(np.ceil(needed / 2.0)), real=True)


def _log_weights(terms: list[tuple[Array, float, float]], phi_c: Array, var: float) -> Array:
    """sum over (d, b, phase) of -((d_i - b cos(phi_m + phase))^2 - d_i^2) / (2 sigma^2), shape
    (N, M), as one matrix product."""
    rows = [b * np.cos(phi_c + phase) / var for _, b, phase in terms]
    rows.append(-0.5 * sum(b * b * np.cos(phi_c + phase) ** 2 for _, b, phase in terms) / var)
    design = np.column_stack([d for d, _, _ in terms] + [np.ones_like(terms[0][0])])
    return design @ np.vstack(rows)


def _shifted_exp(log_w: Array) -> tuple[Array, Array]:
    """(exp(log_w - max_m log_w), max_m log_w), in place; exponents are clipped at -500 so that
    no subnormal numbers (slow, and irrelevant at 1e-217) reach the products that follow."""
    top = log_w.max(axis=1)
    log_w -= top[:, None]
    np.maximum(log_w, -500.0, out=log_w)
    return np.exp(log_w, out=log_w), top


_PAIRS = np.triu_indices(7)


def _marginal_estep(x: Array, y: Array, q: Array, phi_c: Array) -> tuple[float, Array, Array]:
    """Log-likelihood with phi_c marginalized on the grid, per-point scores (N, 6) and the
    observed information (6, 6), at q = (A_x, A_y, B_x, B_y, Phi, ln sigma).

    p_i = (1/M) sum_m N(x_i | A_x + B_x cos phi_m) N(y_i | A_y + B_y cos(phi_m + Phi)). Scores by
    Fisher's identity, s_i = E_i[d l_c / dq] (posterior mean over phi_c of the complete-data
    score); information by Louis' identity, I = sum_i E_i[-d2 l_c / dq2] - Cov_i[d l_c / dq].
    Every complete-data score component is linear, with per-point coefficients, in the basis
    f = (1, c, c^2, c', c'^2, s', c' s'), c = cos phi_c, c' = cos(phi_c + Phi),
    s' = sin(phi_c + Phi): only the per-point posterior moments of f_k f_l are needed.
    """
    a_x, a_y, b_x, b_y, phi, ln_sigma = q
    var, n = np.exp(2.0 * ln_sigma), x.size
    u, v = x - a_x, y - a_y
    w, top = _shifted_exp(_log_weights([(u, b_x, 0.0), (v, b_y, phi)], phi_c, var))
    c, cp, sp = np.cos(phi_c), np.cos(phi_c + phi), np.sin(phi_c + phi)
    f = np.vstack([np.ones_like(c), c, c * c, cp, cp * cp, sp, cp * sp])
    i, j = _PAIRS
    moments = w @ (f[i] * f[j]).T
    norm = moments[:, 0]
    loglik = float(
        np.sum(top + np.log(norm / phi_c.size) - 0.5 * (u * u + v * v) / var)
        - n * np.log(2.0 * np.pi * var)
    )
    m = np.empty((n, 7, 7))
    m[:, i, j] = m[:, j, i] = moments / norm[:, None]
    mean_f = m[:, 0, :]
    coef = np.zeros((n, 6, 7))  # score_a = sum_k coef[a, k] f_k
    coef[:, 0, 0], coef[:, 0, 1] = u / var, -b_x / var  # A_x: r_x / sigma^2
    coef[:, 1, 0], coef[:, 1, 3] = v / var, -b_y / var  # A_y: r_y / sigma^2
    coef[:, 2, 1], coef[:, 2, 2] = u / var, -b_x / var  # B_x: r_x c / sigma^2
    coef[:, 3, 3], coef[:, 3, 4] = v / var, -b_y / var  # B_y: r_y c' / sigma^2
    coef[:, 4, 5], coef[:, 4, 6] = -b_y * v / var, b_y**2 / var  # Phi: -r_y B_y s' / sigma^2
    coef[:, 5, 0] = (u * u + v * v) / var - 2.0  # ln sigma: |r|^2 / sigma^2 - 2
    coef[:, 5, 1], coef[:, 5, 2] = -2.0 * u * b_x / var, b_x**2 / var
    coef[:, 5, 3], coef[:, 5, 4] = -2.0 * v * b_y / var, b_y**2 / var
    scores = np.einsum("nak,nk->na", coef, mean_f)
    second = np.einsum("nak,nkl,nbl->ab", coef, m, coef, optimize=True)
    e = mean_f.sum(axis=0)
    hess = np.zeros((6, 6))  # sum_i E_i[-d2 l_c / dq2], upper triangle
    hess[0, 0] = hess[1, 1] = n / var
    hess[0, 2], hess[2, 2] = e[1] / var, e[2] / var
    hess[1, 3], hess[1, 4], hess[3, 3] = e[3] / var, -b_y * e[5] / var, e[4] / var
    hess[3, 4] = (v @ mean_f[:, 5] - 2.0 * b_y * e[6]) / var
    hess[4, 4] = (b_y**2 * (n - 2.0 * e[4]) + b_y * (v @ mean_f[:, 3])) / var
    hess[:5, 5] = 2.0 * scores[:, :5].sum(axis=0)
    hess[5, 5] = 2.0 * (scores[:, 5].sum() + 2.0 * n)
    hess = np.triu(hess) + np.triu(hess, 1).T
    return loglik, scores, hess - (second - scores.T @ scores)


def _marginal_ml(
    x: Array, y: Array, q: Array, phi_c: Array, max_iter: int
) -> tuple[Array, Array, int]:
    """Maximize the marginal likelihood by Newton steps with the observed information (BHHH,
    sum_i s_i s_i^T, where that is not positive definite), halving a step until the likelihood
    does not decrease; stop when the Newton decrement g^T I^-1 g < 1e-5 (a remaining step of
    ~0.003 standard deviations). Returns (q, I, iterations)."""
    loglik, scores, info = _marginal_estep(x, y, q, phi_c)
    for it in range(max_iter):
        grad = scores.sum(axis=0)
        if np.all(np.linalg.eigvalsh(info) > 0.0):
            step = np.linalg.solve(info, grad)
        else:
            step = np.linalg.solve(scores.T @ scores, grad)
        if grad @ step < 1e-5:
            return q, info, it
        for _ in range(30):
            new = _marginal_estep(x, y, q + step, phi_c)
            if new[0] >= loglik:
                break
            step = step / 2.0
        else:  # no ascent left: converged to round-off
            return q, info, it
        q, (loglik, scores, info) = q + step, new
    raise _DegenerateError(f"the marginal likelihood did not converge in {max_iter} iterations")


def _phi_posterior(
    x: Array, y: Array, q: Array, phi_c: Array, phi_std_guess: float
) -> tuple[float, float]:
    """Posterior mean and std of Phi on [0, pi] (uniform prior), nuisances fixed at q.

    The likelihood factorizes per point into a circular cross-correlation over the phi_c grid:
    c_i(Phi) = sum_m a_i(phi_m) b_i(phi_m + Phi), a = exp(-(x - A_x - B_x cos)^2 / 2 sigma^2),
    b likewise for y. Its FFT gives c_i on Phi_k = 2 pi k / M (a scan of [0, pi]); on a fine grid
    around the mode, c_i comes from the Fourier series of the same spectra (exact for
    grid-resolved a and b). c_i is floored at 1e-12 of its maximum over the scan (FFT round-off;
    the floor also caps the weight of a gross outlier).
    """
    a_x, a_y, b_x, b_y, phi_hat, ln_sigma = q
    var = np.exp(2.0 * ln_sigma)
    n_grid = phi_c.size
    spec_a, spec_b = (
        np.fft.rfft(_shifted_exp(_log_weights([(d, b, 0.0)], phi_c, var))[0], axis=1)
        for d, b in ((x - a_x, b_x), (y - a_y, b_y))
    )
    cross = np.conj(spec_a) * spec_b
    scan = np.fft.irfft(cross, n=n_grid, axis=1)[:, : n_grid // 2 + 1]
    floor = 1e-12 * scan.max(axis=1, keepdims=True)
    scan_loglik = np.log(np.maximum(scan, floor)).sum(axis=0)
    harmonic = np.arange(cross.shape[1])
    weight = np.where((harmonic == 0) | (harmonic == n_grid // 2), 1.0, 2.0) / n_grid
    spectra_ri = np.hstack([cross.real, cross.imag])
    step = 2.0 * np.pi / n_grid
    scan_best = step * float(np.argmax(scan_loglik))
    center, half_width = phi_hat, max(8.0 * phi_std_guess, 1e-9)
    for _ in range(12):
        fine = np.linspace(max(center - half_width, 0.0), min(center + half_width, np.pi), 65)
        angle = np.outer(harmonic, fine)
        series = np.vstack([weight[:, None] * np.cos(angle), -weight[:, None] * np.sin(angle)])
        loglik = np.log(np.maximum(spectra_ri @ series, floor)).sum(axis=0)
        if scan_loglik.max() > loglik.max() + 1.0 and not fine[0] <= scan_best <= fine[-1]:
            center, half_width = scan_best, max(2.0 * half_width, step)  # a better mode elsewhere
            continue
        post = np.exp(loglik - loglik.max())  # peak 1; an edge is open above 1e-8 (~6 std)
        if (post[0] > 1e-8 and fine[0] > 0.0) or (post[-1] > 1e-8 and fine[-1] < np.pi):
            half_width *= 4.0
            continue
        support = np.flatnonzero(post > 1e-10)
        lo, hi = fine[max(support[0] - 1, 0)], fine[min(support[-1] + 1, fine.size - 1)]
        post /= np.trapezoid(post, fine)
        mean = float(np.trapezoid(fine * post, fine))
        std = float(np.sqrt(np.trapezoid((fine - mean) ** 2 * post, fine)))
        if std >= half_width / 16.0:  # at least 2 points per std
            return mean, std
        center, half_width = 0.5 * (lo + hi), max(0.5 * (hi - lo), 1e-9)  # zoom to the support
    raise _DegenerateError("the posterior of Phi could not be bracketed on [0, pi]")


def _bayesian(
    x: Array, y: Array, p: Array, sigma: float, phi_std: float, max_iter: int, grid_min: int
) -> tuple[Array, float, float, Array | None, int]:
    """Marginal ML of q = (A_x, A_y, B_x, B_y, Phi, ln sigma) from the geometric fit p, then the
    Phi posterior. Below the grid's resolution floor sigma < 3 pi B / PHI_GRID_MAX the nuisances
    stay at the geometric fit (exact there to O(sigma^2)) and sigma at the floor.
    Returns (p, phi_std, sigma, information matrix or None if not optimized, iterations)."""
    sigma_floor = 3.0 * np.pi * min(p[2:4]) / PHI_GRID_MAX
    n_grid = _phi_grid_size(max(sigma, sigma_floor), min(p[2:4]), grid_min)
    phi_c = np.linspace(0.0, 2.0 * np.pi, n_grid, endpoint=False)
    q = np.append(p, np.log(max(sigma, sigma_floor)))
    if sigma <= sigma_floor:  # below the grid's resolution: keep the geometric fit
        guess = max(phi_std, sigma_floor / min(p[2:4]) * np.sqrt(8.0 / x.size))
        phi, cond_std = _phi_posterior(x, y, q, phi_c, guess)
        return np.append(p[:4], phi), cond_std, sigma_floor, None, 0
    q, info, iterations = _marginal_ml(x, y, q, phi_c, max_iter)
    if np.linalg.cond(info) > 1e14:
        raise _DegenerateError("the marginal likelihood has no well-defined maximum")
    q[:5], _ = _canonical(q[:5], np.zeros(0))
    phi, cond_std = _phi_posterior(x, y, q, phi_c, 1.0 / np.sqrt(info[4, 4]))
    inflation = np.sqrt(np.linalg.inv(info)[4, 4] * info[4, 4])
    return np.append(q[:4], phi), cond_std * inflation, float(np.exp(q[5])), info, iterations


def _failure(method: str, n_points: int, message: str) -> EllipseFit:
    nan = float("nan")
    return EllipseFit(nan, nan, nan, nan, nan, nan, nan, n_points, nan, method, False, message)


def fit_ellipse(
    x: ArrayLike,
    y: ArrayLike,
    method: Method = "direct",
    phase_sign: int = 1,
    *,
    max_iter: int = 100,
    phi_c_grid_min: int = 256,
) -> EllipseFit:
    """Fit the gradiometer ellipse to shots x = P_dw, y = P_up and return its phase Phi.

    phase_sign: +1 if the true Phi lies in [0, pi] (e.g. Phi_B ~ +pi/2 added on the upper cloud),
    -1 if in [-pi, 0]; the ellipse alone cannot tell (see the module docstring).
    max_iter: iteration cap of the "geometric" and "bayesian" refinements. phi_c_grid_min: least
    number of phi_c grid points of "bayesian" (more are used when sigma / B is small).

    phi_std_rad: "direct" and "geometric" from the Gauss-Newton information with the t_i
    marginalized, sigma^2 (J^T J)^-1 restricted to p; "bayesian" the posterior std times
    sqrt([I^-1]_PhiPhi I_PhiPhi) for the nuisance correlation. Data that define no ellipse give
    success=False (NaN values, reason in message); invalid arguments raise ValueError.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    if phase_sign not in (1, -1):
        raise ValueError(f"phase_sign must be +1 or -1, not {phase_sign!r}")
    x_arr, y_arr = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x_arr.ndim != 1 or x_arr.shape != y_arr.shape:
        raise ValueError(f"x and y must be 1-D of equal length, got {x_arr.shape}, {y_arr.shape}")
    n = x_arr.size
    bad = int(np.count_nonzero(~(np.isfinite(x_arr) & np.isfinite(y_arr))))
    if bad:
        return _failure(method, n, f"{bad} of {n} points are not finite; drop them before fitting")
    if n < MIN_POINTS:
        return _failure(method, n, f"{n} points; an ellipse fit needs at least {MIN_POINTS}")
    try:
        p = _direct(x_arr, y_arr)
        t = _closest_angles(x_arr - p[0], y_arr - p[1], p)
        r, _, _ = _residuals_jacobians(x_arr, y_arr, p, t)
        sigma = float(np.sqrt(np.sum(r * r) / max(n - 5, 1)))
        if sigma > MAX_NOISE_REL * min(p[2], p[3]):
            raise _DegenerateError(
                f"noise {sigma:.3g} is comparable to the fringe amplitudes "
                f"{p[2]:.3g}, {p[3]:.3g} of the direct fit: no ellipse is resolved"
            )
        iterations = 0
        if method != "direct":
            p, t, iterations = _geometric(x_arr, y_arr, p, max_iter)
            p, t = _canonical(p, t)
    except _DegenerateError as exc:
        return _failure(method, n, str(exc))
    r, jp, jt = _residuals_jacobians(x_arr, y_arr, p, t)
    rss = float(np.sum(r * r))
    sigma = float(np.sqrt(rss / max(n - 5, 1)))
    info, _, _ = _reduced_normal(jp, jt)
    if not np.all(np.isfinite(info)) or np.linalg.cond(info) > 1e14:
        return _failure(method, n, "the ellipse parameters are not determined by these points")
    phi_std = float(np.sqrt(np.linalg.inv(info)[4, 4])) * sigma
    cond = _correlation_condition(info)
    if method == "bayesian":
        try:
            p, phi_std, sigma, m_info, bayes_iterations = _bayesian(
                x_arr, y_arr, p, sigma, phi_std, max_iter, phi_c_grid_min
            )
        except _DegenerateError as exc:
            return _failure(method, n, str(exc))
        iterations += bayes_iterations
        if m_info is not None:
            cond = _correlation_condition(m_info)
    return EllipseFit(
        phi_rad=phase_sign * float(p[4]),
        phi_std_rad=float(phi_std),
        center_x=float(p[0]),
        center_y=float(p[1]),
        amplitude_x=float(p[2]),
        amplitude_y=float(p[3]),
        noise_std=sigma,
        n_points=n,
        residual_rms=float(np.sqrt(rss / n)),
        method=method,
        success=True,
        message="ok",
        iterations=iterations,
        condition_number=cond,
    )
