"""Intrinsic (stress-free) shapes of 2D fiber stacks for the bead-spring simulations.

Units are reduced Lennard-Jones units throughout the simulation package: lengths in σ (the
bead size), energies in ε, forces in ε/σ, the bending modulus κ in ε·σ and the 2D stress
P^(2d) in ε/σ².

Every fiber has ``n_beads`` beads on the *same* uniform x grid x_i = i·h, h = σ, so the
projected length and the periodic box length are L_x = n_beads·σ.  Fibers are periodic
along x: bead ``n_beads − 1`` is bonded to bead 0 of the next image.  This is exact for the
shapes used here — sinusoids with an integer number of waves per box, and sums of clamped
modes Φ_k, which vanish with their slope at both ends and are therefore C¹-periodic — so a
fiber closes on itself without free ends (the clamped modes' curvature may jump at the
seam; the reference angle there is simply the intrinsic one).

With a uniform x spacing the discrete bending energy Σ (k_θ/2)(φ_i − φ0_i)² tends to
(k_θ h/2)∫(ζ'' − ζ0'')² dx, i.e. κ = k_θ h = k_θ σ, for every fiber whatever its shape.
The bond rest lengths are the intrinsic chord lengths (≈ σ(1 + ζ0'²/2), within 1 % of σ for
the small slopes allowed), so the intrinsic shape carries no tension.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import validate
from ..errors import InputError
from ..modes import clamped_modes, clamped_roots, project
from ..pld import pld_spectrum, random_pld_amplitudes

__all__ = [
    "Stack",
    "ref_stack",
    "smd_stack",
    "pld_stack",
    "make_stack",
    "realised_spectrum",
    "MAX_SLOPE",
]

#: Largest intrinsic slope |ζ0'| accepted: the continuum theory is small-slope, and the
#: beads must resolve the shape.
MAX_SLOPE = 0.35


@dataclass(frozen=True)
class Stack:
    """Intrinsic shapes of a stack of fibers on a common periodic x grid (reduced LJ units).

    Attributes
    ----------
    kind : {"ref", "smd", "pld"}
    x : ndarray, shape (n_beads,)
        Bead abscissae x_i = i σ (σ).
    zeta0 : ndarray, shape (n_fibers, n_beads)
        Intrinsic transverse shapes ζ0_n(x_i) (σ), mean over x not removed (clamped-mode sums
        and sinusoids have ζ0 of zero mean or close to it; only differences matter).
    Lx : float
        Box length and projected fiber length (σ).
    kappa : float
        Bending modulus κ = k_θ σ (ε σ).
    params : dict
        The builder's parameters (for the run's metadata).
    wavelength : float
        Wavelength λ of the first mode kept (σ): 2π/q_kmin for PLD, L_x/n_waves otherwise.
    design_q, design_z : ndarray
        The spectrum the shapes were drawn from (PLD only; empty otherwise), 1/σ and σ².
    """

    kind: str
    x: np.ndarray
    zeta0: np.ndarray
    Lx: float
    kappa: float
    params: dict
    wavelength: float
    design_q: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    design_z: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @property
    def n_fibers(self) -> int:
        return int(self.zeta0.shape[0])

    @property
    def n_beads(self) -> int:
        return int(self.zeta0.shape[1])

    @property
    def max_slope(self) -> float:
        """Largest |Δζ0/Δx| over all bonds (dimensionless)."""
        dz = np.diff(self.zeta0, axis=1, append=self.zeta0[:, :1])
        return float(np.max(np.abs(dz)) / (self.Lx / self.n_beads))


def _finish(kind, zeta0, kappa, params, wavelength, q=None, z=None):
    n_beads = zeta0.shape[1]
    x = np.arange(n_beads, dtype=float)
    stack = Stack(
        kind=kind,
        x=x,
        zeta0=np.ascontiguousarray(zeta0, dtype=float),
        Lx=float(n_beads),
        kappa=float(kappa),
        params=dict(params),
        wavelength=float(wavelength),
        design_q=np.zeros(0) if q is None else np.asarray(q, float),
        design_z=np.zeros(0) if z is None else np.asarray(z, float),
    )
    slope = stack.max_slope
    if slope > MAX_SLOPE:
        raise ValueError(
            f"{kind} stack: intrinsic slope max|ζ0'| = {slope:.3f} exceeds {MAX_SLOPE}; the "
            "small-slope model does not hold and beads cannot resolve the shape (use more "
            "beads per wavelength or a smaller amplitude)"
        )
    return stack


def _waves(n_beads, n_waves):
    n_beads = validate.integer("n_beads", n_beads, 16)
    n_waves = validate.integer("n_waves", n_waves, 1)
    if n_beads / n_waves < 8:
        raise ValueError(f"need at least 8 beads per wavelength, got {n_beads / n_waves:.2f}")
    return n_beads, n_waves


def ref_stack(n_fibers, n_beads, *, n_waves, d0, kappa=2000.0) -> Stack:
    """Ordered reference stack: ζ0_i = (d0/2) cos(2πx/λ + φ_i), φ_i = 0, π, 0, π, …

    Parameters
    ----------
    n_fibers : int
        Number of fibers 𝒩 (≥ 1).
    n_beads : int
        Beads per fiber; L_x = n_beads σ.
    n_waves : int
        Whole wavelengths per box, λ = L_x / n_waves.
    d0 : float
        Peak-to-trough height of each fiber (σ); thin-fiber contact spacing d0 = D0/𝒩.
    kappa : float
        Bending modulus κ = k_θ σ (ε σ).
    """
    n_fibers = validate.integer("n_fibers", n_fibers, 1)
    n_beads, n_waves = _waves(n_beads, n_waves)
    d0 = validate.positive("d0", d0)
    kappa = validate.positive("kappa", kappa)
    u = np.arange(n_beads) / n_beads
    phase = np.pi * (np.arange(n_fibers) % 2)
    zeta0 = 0.5 * d0 * np.cos(2 * np.pi * n_waves * u[None, :] + phase[:, None])
    params = dict(
        kind="ref", n_fibers=n_fibers, n_beads=n_beads, n_waves=n_waves, d0=d0, kappa=kappa
    )
    return _finish("ref", zeta0, kappa, params, n_beads / n_waves)


def smd_stack(
    n_fibers, n_beads, *, n_waves, amplitude, kappa=2000.0, seed=0, wavelength_spread=0.0
) -> Stack:
    """Single-mode-disorder stack: ζ0_i = A cos(2πx/λ_i + φ_i) with φ_i uniform in [0, 2π).

    Parameters
    ----------
    n_fibers, n_beads, n_waves, kappa
        As in :func:`ref_stack`.
    amplitude : float
        A (σ); this is the D0 of :func:`fiberlab.theory.p_smd_2d` (pairs touch at d = 2A).
    seed : int
        Seed of the phases (and wavelengths).
    wavelength_spread : float
        Relative standard deviation of λ_i.  Periodicity needs an integer number of waves per
        box, so the spread is realised by drawing n_waves_i = round(n_waves (1 + s g_i)),
        g_i standard normal, clipped to ≥ 1: it is quantised in steps of 1/n_waves.  Two
        neighbours never share a wave number (a fiber equal to the one below is drawn
        again): a pair with the same λ keeps one phase difference along the whole box and
        touches at 2A|sin(Δφ/2)| < 2A, before the integral's first contact at 2A (with
        n_waves = 10 a quarter of the pairs did, and first contact fell to 1.8A).
    """
    n_fibers = validate.integer("n_fibers", n_fibers, 1)
    n_beads, n_waves = _waves(n_beads, n_waves)
    amplitude = validate.positive("amplitude", amplitude)
    kappa = validate.positive("kappa", kappa)
    spread = float(wavelength_spread)
    if not np.isfinite(spread) or spread < 0:
        raise ValueError(f"wavelength_spread must be >= 0, got {wavelength_spread!r}")
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0.0, 2 * np.pi, n_fibers)
    m = np.full(n_fibers, n_waves)
    if spread > 0:
        # λ_i = L/m_i: a relative spread s of λ is (to first order) a spread s of m_i
        m = np.maximum(1, np.rint(n_waves * (1 + spread * rng.standard_normal(n_fibers))))
        m = _distinct_neighbours(m, n_waves, spread, rng)
        if np.any(n_beads / m < 8):
            raise ValueError("wavelength_spread gives fewer than 8 beads per wavelength")
    u = np.arange(n_beads) / n_beads
    zeta0 = amplitude * np.cos(2 * np.pi * m[:, None] * u[None, :] + phase[:, None])
    params = dict(
        kind="smd",
        n_fibers=n_fibers,
        n_beads=n_beads,
        n_waves=n_waves,
        amplitude=amplitude,
        kappa=kappa,
        seed=int(seed),
        wavelength_spread=spread,
    )
    return _finish("smd", zeta0, kappa, params, n_beads / n_waves)


def _distinct_neighbours(m, n_waves, spread, rng, max_draws=1000):
    """Wave numbers with m[i] ≠ m[i−1]: a repeat is drawn again from the same law."""
    m = m.copy()
    for i in range(1, m.size):
        for _ in range(max_draws):
            if m[i] != m[i - 1]:
                break
            m[i] = max(1.0, np.rint(n_waves * (1 + spread * rng.standard_normal())))
        else:  # a spread so narrow that the law gives one value: step off it
            m[i] = m[i - 1] + 1
    return m


def pld_stack(
    n_fibers, n_beads, *, alpha, zeta_rms, kmin=1, kmax=40, kappa=2000.0, seed=0,
    exact_spectrum=False,
) -> Stack:
    """Power-law-disorder stack: ζ0 = Σ_k a_k Φ_k(x/L_x), a_k ~ N(0, z_k), PLD spectrum z_k.

    Parameters
    ----------
    n_fibers, n_beads, kappa
        As in :func:`ref_stack`.
    alpha : float
        Spectral exponent (> 1).
    zeta_rms : float
        ⟨ζ0²⟩^½ (σ) of the infinite-mode spectrum (:func:`fiberlab.spectra.pld_spectrum`).
    kmin, kmax : int
        First and last clamped mode kept (the paper drops the longest waves, k < kmin, so the
        fibers cannot stack perfectly).
    seed : int
        Seed of the Gaussian amplitudes.
    exact_spectrum : bool
        Rescale each mode's amplitudes so that their mean square over the stack's fibers is
        exactly z_k (the shapes stay random: signs and the mix of modes per fiber are the
        draw's).  A stack of a few fibers then realises the spectrum it was drawn from,
        instead of a sample of it (with 20 fibers the low modes, which set the stress near
        contact, scatter by ~30 %).  Default off: the Φ_num table's stacks are plain draws.
    """
    n_fibers = validate.integer("n_fibers", n_fibers, 1)
    n_beads = validate.integer("n_beads", n_beads, 16)
    kmin = validate.integer("kmin", kmin, 0)
    kmax = validate.integer("kmax", kmax, kmin)
    zeta_rms = validate.positive("zeta_rms", zeta_rms)
    kappa = validate.positive("kappa", kappa)
    Lx = float(n_beads)
    beta = clamped_roots(kmax + 1)
    if 2 * np.pi * n_beads / beta[-1] < 8:
        raise ValueError(f"kmax = {kmax} leaves fewer than 8 beads per shortest wavelength")
    q, z = pld_spectrum(Lx, zeta_rms, alpha, kmin, kmax, exact_q=True)
    rng = np.random.default_rng(seed)
    a = random_pld_amplitudes(z, n_fibers, rng)
    if exact_spectrum:
        ms = np.mean(a**2, axis=0)
        a = a * np.sqrt(np.divide(z, ms, out=np.ones_like(z), where=ms > 0))
    u = np.arange(n_beads) / n_beads
    phi = clamped_modes(u, kmax + 1)[kmin:]
    zeta0 = a @ phi
    params = dict(
        kind="pld",
        n_fibers=n_fibers,
        n_beads=n_beads,
        alpha=float(alpha),
        zeta_rms=zeta_rms,
        kmin=kmin,
        kmax=kmax,
        kappa=kappa,
        seed=int(seed),
    )
    if exact_spectrum:  # only when set, so that every run made before keeps its identity
        params["exact_spectrum"] = True
    return _finish("pld", zeta0, kappa, params, 2 * np.pi / q[0], q, z)


def make_stack(kind: str, **params) -> Stack:
    """Build a stack by name: ``make_stack("pld", n_fibers=20, n_beads=500, alpha=2, …)``.

    The builders raise ValueError on a bad argument.  ``make_stack`` is what the sweep file
    and the paper pipeline's settings go through, and it reports an unknown kind, an unknown
    or missing key and a bad value as :class:`~fiberlab.errors.InputError` (same message), so
    that those callers name the file and carry on.
    """
    builders = {"ref": ref_stack, "smd": smd_stack, "pld": pld_stack}
    if kind not in builders:
        raise InputError(f"unknown system kind {kind!r}; expected one of {sorted(builders)}")
    try:
        return builders[kind](**params)
    except TypeError as exc:  # unknown or missing keyword
        raise InputError(f"{kind} system: {exc}") from exc
    except ValueError as exc:  # a bad value
        raise InputError(str(exc)) from exc


def realised_spectrum(stack: Stack, n_modes: int | None = None):
    """Spectrum of the shapes actually built: z_k = mean over fibers of a_k², a_k from projection.

    Each periodic fiber is closed (the point x = L_x repeats bead 0) and projected on the
    clamped modes with :func:`fiberlab.modes.project`, so P_self can be computed from the
    system's *own* shapes rather than the design spectrum.

    Parameters
    ----------
    stack : Stack
    n_modes : int, optional
        Modes to project on; default kmax + 1 for PLD, else 4·n_waves + 8 (capped so that a
        wavelength spans at least 6 beads).

    Returns
    -------
    q : ndarray (1/σ), exact clamped wavenumbers β_k/L_x
    z : ndarray (σ²)
    a : ndarray, shape (n_fibers, n_modes) (σ), per-fiber amplitudes
    """
    if n_modes is None:
        if stack.kind == "pld":
            n_modes = int(stack.params["kmax"]) + 1
        else:
            n_modes = 4 * int(stack.params["n_waves"]) + 8
        n_modes = min(n_modes, max(1, int(stack.n_beads / 3) - 2))
    x = np.append(stack.x, stack.Lx)
    a = np.array([project(x, np.append(zf, zf[0]), n_modes) for zf in stack.zeta0])
    q = clamped_roots(n_modes) / stack.Lx
    return q, np.mean(a**2, axis=0), a
