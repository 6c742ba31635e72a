"""The power-law-disorder (PLD) model of a fiber's shape: ⟨ζ²_q⟩ ∝ q^(−α) on clamped modes.

A model, below the stages: the simulations (:mod:`fiberlab.sim`), the synthetic data
(:mod:`fiberlab.synth`) and the design draw shapes from it; :mod:`fiberlab.spectra`, which
measures spectra, re-exports it.
"""

from __future__ import annotations

import numpy as np
from scipy.special import zeta as hurwitz_zeta

from . import validate
from .modes import clamped_roots

__all__ = ["pld_spectrum", "random_pld_amplitudes"]


def pld_spectrum(L, zeta_rms, alpha, kmin=0, kmax=299, *, exact_q=True):
    """Power-law-disorder spectrum ⟨ζ²_{0,q_k}⟩ on the clamped modes k = kmin … kmax.

    z_k = ⟨ζ0²⟩ (k + 3/2)^−α / ζ_H(α, kmin + 3/2),  q_k = β_k/L,

    so that Σ_k z_k → ⟨ζ0²⟩ = zeta_rms² as kmax → ∞ (ζ_H is the Hurwitz zeta function;
    β_k the roots of cos β cosh β = 1, :func:`fiberlab.modes.clamped_roots`).  The law is a
    power law in the mode label (k + 3/2)π/L, the roots' asymptote; q_k are the exact roots
    the shapes are projected on (:func:`fiberlab.modes.wavenumbers`) and the simulated
    stacks are built on, which differ from the label by 0.37 % at k = 0, 1e-4 at k = 1,
    3e-6 at k = 2 and < 1e-7 from k = 3 on.

    Parameters
    ----------
    L : float
        Projected fiber length (m).
    zeta_rms : float
        Root-mean-square amplitude ⟨ζ0²⟩^½ (m) of the infinite-mode spectrum.
    alpha : float
        Spectral exponent, > 1 (the sum diverges otherwise).
    kmin, kmax : int
        First and last mode index kept (k = 0 is the first clamped mode, β_0 = 4.730).
    exact_q : bool, optional
        True (default): q_k = β_k/L.  False: the asymptote (k + 3/2)π/L, in which z is an
        exact power law (kept for comparison with formulas written on it).  z is the same
        either way.

    Returns
    -------
    q : ndarray (1/m)
    z : ndarray (m²)

    Examples
    --------
    Ten modes of a 2 cm fiber with 50 µm rms roughness and α = 3: z_k ∝ (k + 3/2)^−α, and the
    ten modes hold nearly all of ⟨ζ0²⟩.

    >>> from fiberlab import pld_spectrum
    >>> q, z = pld_spectrum(0.02, 50e-6, 3.0, kmax=9)
    >>> len(q), f"{q[0]:.1f}", f"{q[0] * 0.02:.5f}"  # β_0/L
    (10, '236.5', '4.73004')
    >>> f"{z[0] / z[1]:.4f}", f"{(2.5 / 1.5) ** 3:.4f}"
    ('4.6296', '4.6296')
    >>> f"{z.sum() ** 0.5 * 1e6:.2f}"  # µm
    '49.75'
    """
    L = validate.positive("L", L)
    zeta_rms = validate.positive("zeta_rms", zeta_rms)
    if not np.isfinite(alpha) or alpha <= 1:
        raise ValueError(f"alpha must be > 1 for a normalisable spectrum, got {alpha!r}")
    if not (0 <= kmin <= kmax):
        raise ValueError(f"need 0 <= kmin <= kmax, got kmin={kmin}, kmax={kmax}")
    k = np.arange(kmin, kmax + 1)
    z = zeta_rms**2 * (k + 1.5) ** (-float(alpha)) / hurwitz_zeta(alpha, kmin + 1.5)
    if exact_q:
        q = clamped_roots(kmax + 1)[kmin:] / L
    else:
        q = (k + 1.5) * np.pi / L
    return q, z


def random_pld_amplitudes(z, n_fibers, rng=None):
    """Gaussian mode amplitudes a_k ~ N(0, z_k) for ``n_fibers`` independent fibers.

    Parameters
    ----------
    z : array_like, shape (K,)
        Mode variances (m²), e.g. from :func:`pld_spectrum`.
    n_fibers : int
    rng : numpy.random.Generator or int, optional

    Returns
    -------
    ndarray, shape (n_fibers, K) (m)

    Examples
    --------
    >>> import numpy as np
    >>> from fiberlab import pld_spectrum, random_pld_amplitudes
    >>> q, z = pld_spectrum(0.02, 50e-6, 3.0, kmax=9)
    >>> a = random_pld_amplitudes(z, 4000, rng=1)
    >>> a.shape
    (4000, 10)
    >>> bool(np.allclose(a.var(axis=0) / z, 1.0, atol=0.1))  # variances z_k
    True
    """
    z = np.asarray(z, dtype=float)
    if z.ndim != 1 or z.size == 0 or np.any(~np.isfinite(z)) or np.any(z < 0):
        raise ValueError("z must be a non-empty 1-D array of finite variances >= 0")
    n_fibers = validate.integer("n_fibers", n_fibers, 1)
    rng = np.random.default_rng(rng)
    return rng.standard_normal((n_fibers, z.size)) * np.sqrt(z)
