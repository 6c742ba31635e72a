"""Slow, independent references for the equation-of-state solvers of :mod:`fiberlab.theory`.

The exact truth that tests/test_theory.py and benchmarks/theory.py measure the fast solvers
against.

:class:`ReferenceEOS` — the self-consistent equation of state, written separately from
fiberlab.theory on purpose: no closed-form H, no factored difference, no w-variable, no
Legendre panels.  It integrates the ODE system

    dΔH/du = B F'(B) (B − B0),    dI/du = F'(B) (B − B0) / sqrt(2 ΔH),

in u = log(B/B0 − 1) with DOP853 (rtol 1e-13), where F'(B) = Σ z q⁶ (4B/κ + q⁴)^(−3/2),
ΔH = H(B) − H(B0) and I(B) = ∫_{B0}^{B} F'/P.  The closure d(B → ∞) = 0 gives
d0 = I(∞) (brentq on B0); d(B) = I(∞) − I(B); P = sqrt(2 ΔH).

:func:`smd_mpmath` — the SMD integral as written in the paper, at 40 digits (mpmath, from
the ``test`` extra).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq


class ReferenceEOS:
    """Self-consistent P(d) of spectrum (q, z) at bending modulus κ, closed at d0; B0 is
    sought by brentq in ``B0_bracket``.  :meth:`pressure` gives P at gaps d."""

    def __init__(self, q, z, kappa, d0, B0_bracket):
        self.q = np.asarray(q, float)
        self.z = np.asarray(z, float)
        self.kappa = float(kappa)
        self.d0 = float(d0)
        lo, hi = B0_bracket
        self.B0 = brentq(lambda B0: self._closure(B0)[0] - self.d0, lo, hi, xtol=1e-300, rtol=1e-14)
        self.total, self.sol, self.u_end = self._closure(self.B0, dense=True)

    def fprime(self, B):
        b = 4.0 * B / self.kappa
        return np.sum(self.z * self.q**6 * (b + self.q**4) ** -1.5)

    def _rhs(self, u, y, B0):
        dB = B0 * np.exp(u)
        B = B0 + dB
        fp = self.fprime(B)
        return [B * fp * dB, fp * dB / np.sqrt(2.0 * max(y[0], 1e-300))]

    def _closure(self, B0, dense=False):
        u0 = -40.0
        dB0 = B0 * np.exp(u0)
        fp0 = self.fprime(B0)
        y0 = [B0 * fp0 * dB0, np.sqrt(2.0 * fp0 * dB0 / B0)]
        b_sat = self.kappa * np.max(self.q) ** 4 / 4.0
        u_end = np.log(1e14 * max(b_sat, B0) / B0)
        sol = solve_ivp(
            self._rhs,
            (u0, u_end),
            y0,
            method="DOP853",
            rtol=1e-13,
            atol=[0, 0],
            args=(B0,),
            dense_output=dense,
        )
        B_end = B0 * (1 + np.exp(u_end))
        P_end = np.sqrt(2.0 * sol.y[0, -1])
        # past saturation F' ∝ B^(−3/2) and P ∝ B^(1/4): ∫_B^∞ F'/P = B F'(B)/(0.75 P(B))
        tail = B_end * self.fprime(B_end) / (0.75 * P_end)
        return sol.y[1, -1] + tail, sol, u_end

    def pressure(self, d):
        out = []
        for di in np.atleast_1d(d):
            if di >= self.d0:
                out.append(0.0)
                continue
            need = self.total - di  # I(B) at the sought state
            u = brentq(
                lambda u, need=need: self.sol.sol(u)[1] - need, -40.0, self.u_end, xtol=1e-14
            )
            out.append(np.sqrt(2.0 * self.sol.sol(u)[0]))
        return np.asarray(out)


def smd_mpmath(r):
    """Reference: the SMD integral as written in the paper, at 40 digits (tanh–sinh).

    Compare with :func:`fiberlab.theory.p_smd_normalised`; needs ``mpmath``.
    """
    import mpmath

    with mpmath.workdps(40):
        r = mpmath.mpf(r)
        u_max = mpmath.acos(r - 1) / (2 * mpmath.pi)

        def f(u):
            return (1 + mpmath.cos(2 * mpmath.pi * u) - r) / ((1 - 2 * u) ** 4 * (1 + 4 * u) ** 2)

        # split geometrically towards u_max, where the integrand peaks for small r
        gap = mpmath.mpf(0.5) - u_max
        pts = (
            [mpmath.mpf(0)]
            + [
                u_max - (u_max) * mpmath.mpf(10) ** (-j)
                for j in range(1, 16)
                if u_max * mpmath.mpf(10) ** (-j) > gap / 10
            ]
            + [u_max]
        )
        return float(2 * mpmath.quad(f, pts))
