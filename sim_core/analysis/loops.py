"""The controllers as the kernel runs them, sample by sample in z, and the loop they close with the plant: its
linear equations at each frequency, their solution for unit inputs and the loop gain at the plant input."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers import ADRC, MFC, PD
from ..controllers.adrc import discretize
from ..controllers.derivative import algebraic_weights, difference_weights
from .plant import _Plant
from .types import Array, CArray


def _fir(weights: Array, zinv: CArray) -> CArray:
    """sum_k w_k z^-(len-1-k) (weights oldest sample first): blocks of 32 powers of z^-1 by one matrix product,
    the blocks then by Horner in z^-32 (a long window costs len/32 vector operations, not len)."""
    coef = weights[::-1]  # coef[p] multiplies z^-p
    block = min(32, coef.shape[0])
    nb = -(-coef.shape[0] // block)
    padded = np.zeros(nb * block)
    padded[: coef.shape[0]] = coef
    powers = zinv[:, None] ** np.arange(block)  # (nw, block)
    blocks = np.ascontiguousarray(padded.reshape(nb, block).T)
    # real and imaginary parts apart, by einsum's own loop: a complex-by-real matmul misses BLAS, and BLAS's
    # threads cost more than they bring on matrices this small (the server computes this beside its workers)
    parts = np.einsum("fb,bn->fn", powers.real, blocks) + 1j * np.einsum("fb,bn->fn", powers.imag, blocks)
    step = zinv**block
    out = parts[:, -1]
    for j in range(nb - 2, -1, -1):
        out = out * step + parts[:, j]
    result: CArray = out.astype(np.complex128, copy=False)
    return result


# ------------------------------------------------------------------------------------------ the loop

# unknown phasors: plant state qm, qm'; the plant's voltage U_p; the controller's voltage U_c; then the
# controller's states (ADRC: the ESO's predicted state; PID: the integral)
_QM, _DQM, _UP, _UC, _XC = 0, 1, 2, 3, 4
# exogenous phasors at the samples: r, r', r'', d_out, d_out', d_out'', noise, v_in, tau_d; the plant forcing
# of v_in and tau_d between samples is added per frequency
_R, _DR, _DDR, _DO, _DDO, _DDDO, _N, _VIN, _TAU = range(9)
_NEXO = 9


@dataclass(frozen=True)
class _Loop:
    """The loop's linear equations at each frequency: M v = X w for exogenous phasors w."""

    M: CArray  # (nw, k, k)
    X: CArray  # (nw, k, NEXO)
    out: dict[str, CArray]  # output = out[name] @ [v, w] per frequency: (nw, k + NEXO)
    neg: int  # the largest power of z^-1 in M (for the characteristic polynomial)


def _build_z(lane: ADRC | MFC | PD, pl: _Plant, ts: float, z: CArray, unity: bool = False) -> _Loop:
    """The closed loop's equations at the points ``z`` (exp(j omega T_s) for the frequencies omega); ``unity``:
    ``z`` are the len(z)-th roots of unity exp(2 pi j k / len(z)), k = 0, 1, ..., where an FIR is an FFT."""
    nw = z.shape[0]
    zinv = 1.0 / z
    n_obs = lane.order if isinstance(lane, ADRC) else (1 if isinstance(lane, PD) and lane.ki > 0 else 0)
    k = _XC + n_obs
    M = np.zeros((nw, k, k), dtype=np.complex128)
    X = np.zeros((nw, k, _NEXO), dtype=np.complex128)
    g = pl.out_gain
    # plant: z x - Ad x - bd U_p = forcing (added per input by the caller)
    for i in range(2):
        M[:, i, _QM] = -pl.Ad[i, 0]
        M[:, i, _DQM] = -pl.Ad[i, 1]
        M[:, i, i] += z
        M[:, i, _UP] = -pl.bd[i]
    # the plant's voltage is the controller's (row 2; the loop gain breaks the loop here)
    M[:, _UP, _UP] = 1.0
    M[:, _UP, _UC] = -1.0
    row = _UC
    # y = g qm + d_out + noise as a row over [v, w]
    y_row = np.zeros((nw, k + _NEXO), dtype=np.complex128)
    y_row[:, _QM] = g
    y_row[:, k + _DO] = 1.0
    y_row[:, k + _N] = 1.0
    out: dict[str, CArray] = {"y": y_row, "u": np.zeros_like(y_row)}
    out["u"][:, _UC] = 1.0
    e_row = -y_row.copy()
    e_row[:, k + _R] += 1.0
    out["e"] = e_row
    neg = 0
    if isinstance(lane, ADRC):
        eso, Ao, Kc = _eso_recursion(lane, ts)
        n = lane.order
        Lc, Gam = eso.Lc, eso.Gamma
        # b u + kp y + kd xc1 + xc2 = r'' + kp r + kd r'
        gy = lane.kp + lane.kd * Lc[1] + Lc[2]
        M[:, row, _UC] = lane.beta_hat
        M[:, row, _QM] = gy * g
        M[:, row, _XC + 0] = -(lane.kd * Lc[1] + Lc[2])
        M[:, row, _XC + 1] = lane.kd
        M[:, row, _XC + 2] = 1.0
        X[:, row, _DDR] = 1.0
        X[:, row, _R] = lane.kp
        X[:, row, _DR] = lane.kd
        X[:, row, _DO] = -gy
        X[:, row, _N] = -gy
        for i in range(n):
            r = _XC + i
            M[:, r, _XC:_XC + n] = -Ao[i]
            M[:, r, r] += z
            M[:, r, _QM] = -Kc[i] * g
            M[:, r, _UC] = -Gam[i]
            X[:, r, _DO] = Kc[i]
            X[:, r, _N] = Kc[i]
        # d_hat = xc2 = xh2 + Lc2 (y - xh0)
        d = Lc[2] * y_row
        d[:, _XC + 2] += 1.0
        d[:, _XC + 0] -= Lc[2]
        out["d_hat"] = d
        return _Loop(M, X, out, neg)
    exact = lane.derivative == "exact"
    if not exact:
        w1, w2 = (algebraic_weights(lane.window, ts) if lane.derivative == "algebraic"
                  else difference_weights(ts))
        if unity and z.shape[0] >= w1.shape[0]:
            # sum_p c_p z_k^-p = sum_p c_p exp(-2 pi j k p / N): the FFT of the weights, newest first
            W1, W2 = np.fft.fft(w1[::-1], z.shape[0]), np.fft.fft(w2[::-1], z.shape[0])
        else:
            W1, W2 = _fir(w1, zinv), _fir(w2, zinv)
        neg = w1.shape[0] - 1
    # the exact estimator: y' = g qm' + d_out', y'' = g qm''(with u(n-1)) + d_out''
    acc_row = np.zeros((nw, k + _NEXO), dtype=np.complex128)  # g qm'' at t_n with U_p(n-1), v_in(n), tau(n)
    acc_row[:, _QM] = g * pl.A[1, 0]
    acc_row[:, _DQM] = g * pl.A[1, 1]
    acc_row[:, _UP] = g * pl.b_v[1] * zinv
    acc_row[:, k + _VIN] = g * pl.b_v[1]
    acc_row[:, k + _TAU] = g * pl.b_tau[1]
    if exact:
        dy_row = np.zeros_like(y_row)
        dy_row[:, _DQM] = g
        dy_row[:, k + _DDO] = 1.0
        ddy_row = acc_row.copy()
        ddy_row[:, k + _DDDO] += 1.0
    else:
        dy_row = W1[:, None] * y_row
        ddy_row = W2[:, None] * y_row
    b = lane.b_hat
    # b u - [u(n-1) b, MFC] - r'' - kp e - kd (r' - y') + [F: y'', MFC] - [I, PID] = 0, as a row over [v, w]
    law = np.zeros_like(y_row)
    law[:, _UC] = b
    law[:, k + _DDR] -= 1.0
    law -= lane.kp * e_row
    law[:, k + _DR] -= lane.kd
    law += lane.kd * dy_row
    if isinstance(lane, MFC):
        f_row = ddy_row.copy()  # eq. (24): F = y'' - alpha_hat u(n-1)
        f_row[:, _UC] -= b * zinv
        law += f_row
        out["d_hat"] = f_row
        neg = max(neg, 1)
    elif n_obs:
        law[:, _XC] -= 1.0
        # I(n+1) = I(n) + k_i T_s e(n)
        r = _XC
        i_row = -lane.ki * ts * e_row
        i_row[:, _XC] += z - 1.0
        M[:, r, :] = i_row[:, :k]
        X[:, r, :] = -i_row[:, k:]
    M[:, row, :] = law[:, :k]
    X[:, row, :] = -law[:, k:]
    return _Loop(M, X, out, neg)


def _exogenous(name: str, omega: Array, z: CArray, pl: _Plant) -> tuple[CArray, CArray]:
    """For a unit sine at input ``name``: the exogenous phasors w (nw, NEXO) and the plant forcing (nw, 2)."""
    nw = omega.shape[0]
    s = 1j * omega
    w = np.zeros((nw, _NEXO), dtype=np.complex128)
    force = np.zeros((nw, 2), dtype=np.complex128)
    if name == "reference":
        w[:, _R], w[:, _DR], w[:, _DDR] = 1.0, s, s * s
    elif name == "output_disturbance":
        w[:, _DO], w[:, _DDO], w[:, _DDDO] = 1.0, s, s * s
    elif name == "noise":
        w[:, _N] = 1.0
    else:
        bvec = pl.b_v if name == "input_disturbance" else pl.b_tau
        w[:, _VIN if name == "input_disturbance" else _TAU] = 1.0
        # x(T) from x(0) = 0 under the sine e^{s t} = (e^{s T} I - e^{A T}) (s I - A)^-1 b (the matrices commute)
        eye = np.eye(2)
        sIA = s[:, None, None] * eye - pl.A
        part = np.linalg.solve(sIA, np.broadcast_to(bvec, (nw, 2))[..., None])[..., 0]
        force = z[:, None] * part - part @ pl.Ad.T
    return w, force


def _solve(loop: _Loop, w: CArray, force: CArray) -> tuple[CArray, dict[str, CArray]]:
    """The unknown phasors v (nw, k, m) and the outputs (nw, m) for m sets of exogenous phasors w (nw, NEXO, m)
    and plant forcings (nw, 2, m)."""
    rhs = loop.X @ w
    rhs[:, :2] += force
    v: CArray = np.linalg.solve(loop.M, rhs).astype(np.complex128, copy=False)
    full = np.concatenate([v, w], axis=1)
    return v, {name: np.einsum("fi,fim->fm", row, full) for name, row in loop.out.items()}


def _loop_gain(loop: _Loop) -> CArray:
    """L = -U_c / U_p with the loop broken at the plant input (every exogenous input zero)."""
    M = loop.M.copy()
    M[:, _UP, _UC] = 0.0  # U_p is no longer the controller's voltage, but the unit input
    rhs = np.zeros(M.shape[:2], dtype=np.complex128)
    rhs[:, _UP] = 1.0
    v: CArray = np.linalg.solve(M, rhs[..., None])[..., 0].astype(np.complex128, copy=False)
    result: CArray = -v[:, _UC]
    return result



def _estimator(lane: MFC | PD, ts: float) -> tuple[Array, Array] | None:
    """The FIR weights (oldest sample first) of y' and y'', or None for the exact derivatives."""
    if lane.derivative == "exact":
        return None
    return algebraic_weights(lane.window, ts) if lane.derivative == "algebraic" else difference_weights(ts)


def _controller_order(lane: ADRC | MFC | PD, ts: float) -> int:
    """States of the controller as a state space: the ESO's, or the estimator's delay line, u(n-1) and the
    integral."""
    if isinstance(lane, ADRC):
        return lane.order
    line = 0 if lane.derivative == "exact" else (lane.window if lane.derivative == "algebraic" else 3) - 1
    return line + (1 if isinstance(lane, MFC) else int(lane.ki > 0))


def _controller_ss(lane: ADRC | MFC | PD, pl: _Plant, ts: float) -> Any:
    """The controller as the kernel runs it, as a discrete-time state space from the plant's outputs [y, y',
    y''] (see :func:`_plant`; only the exact estimator reads the last two) to the
    voltage u, every reference and disturbance zero. With the plant it is the loop whose poles python-control
    computes; the frequency responses come from the same equations in z (:func:`_build_z`), and a test holds
    the two equal."""
    import control as ct

    if isinstance(lane, ADRC):
        eso, Ao, Kc = _eso_recursion(lane, ts)
        n = lane.order
        Lc, Gam = eso.Lc, eso.Gamma
        # eqs. (9), (19) from the corrected state xc = xh + Lc (y - xh0): u = -(kp y + kd xc1 + xc2) / b
        Cu = np.zeros(n)
        Cu[0] = lane.kd * Lc[1] + Lc[2]
        Cu[1], Cu[2] = -lane.kd, -1.0
        Cu /= lane.beta_hat
        du = -(lane.kp + lane.kd * Lc[1] + Lc[2]) / lane.beta_hat
        A = Ao + np.outer(Gam, Cu)
        B = np.zeros((n, 3))
        B[:, 0] = Kc + Gam * du
        D = np.array([[du, 0.0, 0.0]])
        return ct.ss(A, B, Cu[None, :], D, ts)
    b = lane.b_hat
    weights = _estimator(lane, ts)
    m = 0 if weights is None else weights[0].shape[0] - 1  # the delay line y(n-1) ... y(n-m)
    mfc = isinstance(lane, MFC)
    ki = lane.ki if isinstance(lane, PD) else 0.0
    integral = ki > 0
    k = m + int(mfc) + int(integral)
    A = np.zeros((k, k))
    B = np.zeros((k, 3))
    C = np.zeros(k)
    D = np.zeros(3)
    if m > 1:
        A[1:m, : m - 1] = np.eye(m - 1)
    if m:
        B[0, 0] = 1.0
    # y' and y'' as rows over [states], [inputs]
    dy_x, dy_in, ddy_x, ddy_in = np.zeros(k), np.zeros(3), np.zeros(k), np.zeros(3)
    if weights is None:
        dy_in[1] = 1.0
        ddy_in[2] = 1.0
    else:
        w1, w2 = weights[0][::-1], weights[1][::-1]  # newest first: w[0] multiplies y(n), w[i] y(n-i)
        dy_in[0], ddy_in[0] = w1[0], w2[0]
        dy_x[:m], ddy_x[:m] = w1[1:], w2[1:]
    # b u = -kp y - kd y' [+ b u(n-1) - y'', MFC eqs. (17), (24)] [+ I, PID]
    C -= lane.kd * dy_x
    D -= lane.kd * dy_in
    D[0] -= lane.kp
    if mfc:
        C -= ddy_x
        D -= ddy_in
        C[m] += b
    if integral:  # I(n+1) = I(n) + k_i T_s e(n), e = -y
        C[m] += 1.0
        A[m, m] = 1.0
        B[m, 0] = -ki * ts
    C /= b
    D /= b
    if mfc:  # u(n-1) is the state m
        A[m] = C
        B[m] = D
    return ct.ss(A, B, C[None, :], D[None, :], ts)



def _eso_recursion(lane: ADRC, ts: float) -> tuple[Any, Array, Array]:
    """The lane's discrete ESO and its recursion in the predicted state: with the corrected state
    xc = (I - Lc e0') xh + Lc y (u from xc, eqs. (9), (19)) and xh(n+1) = Phi xc + Gam u + Lp (y - xc0),
    xh(n+1) = Ao xh + Kc y + Gam u. Returns (eso, Ao, Kc)."""
    eso = discretize(lane.omega, lane.beta_hat, lane.order, ts, lane.discretization)
    Lc, Lp, Phi = eso.Lc, eso.Lp, eso.Phi
    e0 = np.zeros(lane.order)
    e0[0] = 1.0
    Ao = Phi @ (np.eye(lane.order) - np.outer(Lc, e0)) - (1.0 - Lc[0]) * np.outer(Lp, e0)
    Kc = Phi @ Lc + (1.0 - Lc[0]) * Lp
    return eso, Ao, Kc



def _lumped(v: CArray, lane: ADRC | MFC | PD, pl: _Plant, wx: CArray) -> CArray:
    """The lumped disturbance the estimator chases, D = y'' - b_hat u at t_n+ (the kernel's d_total)."""
    g = pl.out_gain
    acc = pl.A[1, 0] * v[:, _QM] + pl.A[1, 1] * v[:, _DQM] + pl.b_v[1] * (v[:, _UP] + wx[:, _VIN]) \
        + pl.b_tau[1] * wx[:, _TAU]
    result: CArray = g * acc - lane.b_hat * v[:, _UC] + wx[:, _DDDO]  # (nw, m)
    return result
