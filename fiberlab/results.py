"""What each stage hands on: frozen, typed results, and the one mapping to results.json.

Every stage of :mod:`fiberlab.pipeline` returns one of the classes below (or ``None`` when it
did not run).  A :class:`~fiberlab.pipeline.SampleResult` holds them by stage; its
``results.json`` entries and the report are built from them — never from string keys set
across modules.  Each class's :meth:`record` is the part of ``results.json`` it owns; the
keys are documented there and in ``docs/results.md``.

Values are SI; a standard error ends in ``_stderr``, a spread over fibers in ``_sd``.

Every result can be looked at the way an lmfit result can: its ``repr`` is one readable
line (its headline values, written by the report's rounding rule,
:func:`fiberlab.report.format.format_pm`), a notebook shows it as a small table
(``_repr_html_``), ``to_dict()`` gives its results.json entries, ``to_dataframe()`` its
table, and ``plot()`` its figure (a :class:`matplotlib.figure.Figure`, drawn without pyplot).
Neither the ``repr`` nor the table ever prints the arrays, tables or pictures a result holds.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field

import pandas as pd

from .compression import PhiBudget
from .estimate import Estimate, format_pm

__all__ = [
    "Estimate",
    "LinearDensity",
    "ShapesResult",
    "OscillationResult",
    "StretchingResult",
    "KappaResult",
    "CompressionResult",
    "CompressionReplicate",
    "PhiBudget",
    "CycleFit",
    "RelaxationResult",
    "weighing_record",
    "weighing_summary",
    "RECORDERS",
    "pm",
    "value_and_error",
    "html_table",
    "relaxation_param_keys",
]


def pm(value, stderr=None) -> str:
    """``value ± stderr`` by the rounding rule (:func:`fiberlab.estimate.format_pm`; the value
    alone, 3 significant digits, without a usable error)."""
    return format_pm(value, stderr)


def value_and_error(value, err) -> tuple:
    """``value`` and ``err`` as :func:`pm` rounds them, as two texts (a shared power of ten
    goes to each; no usable error: "–"): for "mean 3.7 and sd 1.2", or an error alone."""
    import re

    text = pm(value, err)
    shared = re.fullmatch(r"\((\S+) ± (\S+)\)(e[-+]\d+)", text)
    if shared:
        return shared[1] + shared[3], shared[2] + shared[3]
    parts = text.split(" ± ")
    return (parts[0], parts[1]) if len(parts) == 2 else (text, "–")


def html_table(title: str, rows) -> str:
    """A small HTML table (a caption and one ``label | text`` row per item) for notebooks;
    everything is escaped."""
    cells = "".join(
        f"<tr><th style='text-align:left'>{html.escape(str(label))}</th>"
        f"<td style='text-align:left'>{html.escape(str(text))}</td></tr>"
        for label, text in rows
    )
    return (f"<table><caption style='text-align:left'><b>{html.escape(title)}</b></caption>"
            f"<tbody>{cells}</tbody></table>")  # fmt: skip


class _Inspectable:
    """``to_dict`` (the results.json entries), a one-line ``repr`` and a notebook table for
    stage results."""

    def to_dict(self) -> dict:
        """The result's entries of results.json (JSON-ready)."""
        return self.record()

    def __repr__(self):
        return f"{type(self).__name__}({self._summary()})"

    def _rows(self) -> list:
        """(label, text) of the headline values: the rows of the notebook table."""
        return [("summary", self._summary())]

    def _repr_html_(self):
        return html_table(type(self).__name__, self._rows())


@dataclass(frozen=True, repr=False)
class ShapesResult(_Inspectable):
    """The shapes stage: α with its verdict, the spectrum, the modes it was made from.

    ``fit`` carries α, its bootstrap error, its verdict and the spectrum table; ``modes`` is
    every measured mode (the bootstrap of Φ_exp resamples its fibers); ``theory_modes`` are
    the modes P_self may use (:func:`fiberlab.shapes.select_theory_modes`; None: none may),
    with ``theory_note`` saying why.
    """

    fit: object  # fiberlab.spectra.AlphaFit
    modes: pd.DataFrame = field(repr=False)
    n_fibers: int
    n_free_ends: int
    max_slope: float
    k_max_resolved: int
    zeta_rms_m: float
    theory_modes: pd.DataFrame | None = field(default=None, repr=False)
    theory_note: str = ""
    #: the intrinsic (tangent-angle) spectrum's α fit (fiberlab.intrinsic), over every traced
    #: fiber, those that fold back along their chord included; None when not measured
    intrinsic_fit: object = None
    intrinsic_modes: pd.DataFrame | None = field(default=None, repr=False)
    n_fibers_intrinsic: int = 0
    #: whether the small-slope theory holds for the chord-frame fibers (intrinsic.SlopeCheck)
    slope_check: object = None

    @property
    def ok(self) -> bool:
        return bool(self.fit.ok)

    @property
    def alpha_intrinsic(self) -> Estimate | None:
        """Intrinsic α ± its bootstrap error, or None when withheld or not measured."""
        f = self.intrinsic_fit
        return Estimate(f.alpha, f.alpha_stderr) if f is not None and f.ok else None

    @property
    def small_slope_flag(self) -> str | None:
        """Why the small-slope theory is outside its range for these fibers (None: inside)."""
        return None if self.slope_check is None else self.slope_check.flag

    @property
    def alpha(self) -> Estimate | None:
        """α ± its bootstrap error, or None when withheld."""
        return Estimate(self.fit.alpha, self.fit.alpha_stderr) if self.ok else None

    @property
    def withheld(self) -> str | None:
        """Why α is not a result (None when it is)."""
        return self.fit.withheld

    @property
    def spectrum(self) -> pd.DataFrame:
        return self.fit.spectrum


    def to_dataframe(self) -> pd.DataFrame:
        """The averaged spectrum (``spectrum.csv``)."""
        return self.spectrum.copy()

    def plot(self, *, title="", ax=None):
        """The spectrum with its power-law fit and noise floor (paper Fig. 5), on ``ax``
        when given."""
        return self.fit.plot(title=title, ax=ax)

    def _summary(self):
        alpha = f"α = {self.alpha} (ok)" if self.ok else f"α withheld: {self.withheld}"
        return f"{alpha}, {self.n_fibers} fibers, {self.n_free_ends} with free ends"

    def _rows(self):
        return [
            ("α", str(self.alpha) if self.ok else "–"),
            ("α verdict", "ok" if self.ok else f"withheld: {self.withheld}"),
            ("fibers", f"{self.n_fibers} ({self.n_free_ends} with free ends)"),
            ("⟨ζ0²⟩^½ (m)", pm(self.zeta_rms_m)),
            ("largest slope |ζ0'|", pm(self.max_slope)),
            ("highest resolved mode k", str(self.k_max_resolved)),
            ("spectrum bins", str(len(self.spectrum))),
            ("α intrinsic (tangent angle)", self.intrinsic_summary()),
            ("small-slope model", self.small_slope_flag or "within its range"),
        ]

    def intrinsic_summary(self) -> str:
        """The intrinsic α as the report writes it: value (fibers), or why it is withheld."""
        f = self.intrinsic_fit
        if f is None:
            return "–"
        if not f.ok:
            return f"withheld: {f.withheld}"
        return f"{self.alpha_intrinsic} ({self.n_fibers_intrinsic} fibers)"

    def record(self) -> dict:
        """``alpha``, ``alpha_stderr`` (null when withheld), ``alpha_verdict``,
        ``alpha_fit_range_per_m``, ``alpha_rms_log_residual``, ``alpha_chi2_reduced``,
        ``zeta_rms_m``, ``n_fibers``, ``n_fibers_free_ends``, ``max_slope``,
        ``k_max_resolved``, and ``alpha_withheld`` (the reason) when withheld; the
        intrinsic spectrum's ``alpha_intrinsic``, ``alpha_intrinsic_stderr``,
        ``alpha_intrinsic_verdict``, ``alpha_intrinsic_fit_range_per_m``,
        ``n_fibers_intrinsic`` (``alpha_intrinsic_withheld``); and the small-slope check's
        ``small_slope_*`` keys (:meth:`fiberlab.intrinsic.SlopeCheck.record`)."""
        f = self.fit
        out = {
            "alpha": f.alpha if self.ok else None,
            "alpha_stderr": f.alpha_stderr if self.ok else None,
            "alpha_verdict": f.verdict,
            "alpha_fit_range_per_m": [f.q_min_per_m, f.q_max_per_m],
            "alpha_rms_log_residual": f.rms_log_residual,
            "alpha_chi2_reduced": f.chi2_reduced,
            "zeta_rms_m": self.zeta_rms_m,
            "n_fibers": self.n_fibers,
            "n_fibers_free_ends": self.n_free_ends,
            "max_slope": self.max_slope,
            "k_max_resolved": self.k_max_resolved,
        }
        if not self.ok:
            out["alpha_withheld"] = self.withheld
        g = self.intrinsic_fit
        if g is not None:
            out["alpha_intrinsic"] = g.alpha if g.ok else None
            out["alpha_intrinsic_stderr"] = g.alpha_stderr if g.ok else None
            out["alpha_intrinsic_verdict"] = g.verdict
            out["alpha_intrinsic_fit_range_per_m"] = [g.q_min_per_m, g.q_max_per_m]
            out["n_fibers_intrinsic"] = self.n_fibers_intrinsic
            if not g.ok:
                out["alpha_intrinsic_withheld"] = g.withheld
        if self.slope_check is not None:
            out.update(self.slope_check.record())
        return out


@dataclass(frozen=True)
class LinearDensity:
    """The μ every stage of a sample uses, and where it came from (``"sample.toml"`` or
    ``"masses.csv"``): its standard error, and its spread over the weighed fibers."""

    kg_per_m: float
    stderr_kg_per_m: float = 0.0
    sd_kg_per_m: float | None = None
    source: str = "sample.toml"


def weighing_summary(w) -> str:
    """One line of a :class:`fiberlab.masses.WeighingResult`: μ ± its error, N when known."""
    mu = Estimate(w.linear_density_kg_per_m, w.linear_density_stderr_kg_per_m)
    text = f"μ = {mu} kg/m from {w.n_weighed} fibers"
    if w.fiber_count is not None:
        text += f", N = {pm(w.fiber_count, w.fiber_count_stderr)} from the stack mass"
    return text


def weighing_record(w) -> dict:
    """The weighing's part (a :class:`fiberlab.masses.WeighingResult`):
    ``linear_density_kg_per_m`` with ``_stderr`` (of the mean) and ``_sd`` (over fibers),
    ``n_weighed``, and ``fiber_count_from_mass``/``fiber_count_stderr`` with a stack mass."""
    out = {
        "linear_density_kg_per_m": w.linear_density_kg_per_m,
        "linear_density_stderr_kg_per_m": w.linear_density_stderr_kg_per_m,
        "linear_density_sd_kg_per_m": w.linear_density_sd_kg_per_m,
        "n_weighed": w.n_weighed,
    }
    if w.fiber_count is not None:
        out["fiber_count_from_mass"] = w.fiber_count
        out["fiber_count_stderr"] = w.fiber_count_stderr
    return out


@dataclass(frozen=True, repr=False)
class OscillationResult(_Inspectable):
    """The oscillation stage: κ per recording, their combination, and each trace.

    ``traces`` maps a recording's name to what its figure is drawn from: ``t``, ``y``,
    ``unit``, ``label``, ``fit`` (the damped-sinusoid fit), ``f`` and ``psd``.
    """

    recordings: tuple  # fiberlab.oscillation.CantileverKappa, one per recording
    kappa: object  # KappaEstimate (source "oscillation")
    traces: dict = field(repr=False)
    #: how the recordings were combined (fiberlab.oscillation.OscillationKappa): the method,
    #: the free-length test and clamp offset δ, the recordings left out
    combined: object | None = None

    def record(self) -> dict:
        """``f0_Hz``: the frequency of each recording, in file order;
        ``kappa_oscillation_method`` and, with recordings at several free lengths,
        ``clamp_offset_m``, ``clamp_offset_stderr_m``, ``free_length_p_value`` and
        ``free_length_trend``; ``oscillation_withheld`` (recording → why its fit is no
        result); per recording, in the same order, the gravity sag: ``gravity_parameter``
        (γ = μgL³/κ of the κ reported), ``sag_correction`` (κ_plain/κ − 1),
        ``sag_corrected`` (whether the heavy-cantilever model set κ),
        ``kappa_plain_J_m`` (the weightless formula's κ) and ``clamp_angle_rad``."""
        rec = self.recordings
        out = {
            "f0_Hz": [r.f0_Hz for r in rec],
            "gravity_parameter": [r.gravity_parameter for r in rec],
            "sag_correction": [r.sag_correction for r in rec],
            "sag_corrected": [bool(r.sag_corrected) for r in rec],
            "kappa_plain_J_m": [r.kappa_plain_J_m for r in rec],
            "clamp_angle_rad": [r.clamp_angle_rad for r in rec],
        }
        c = self.combined
        if c is None:
            return out
        out["kappa_oscillation_method"] = c.method
        if c.free_length is not None:
            fl = c.free_length
            out.update(free_length_trend=bool(fl.significant), free_length_p_value=fl.p_value,
                       clamp_offset_m=fl.offset_m,
                       clamp_offset_stderr_m=fl.offset_stderr_m)  # fmt: skip
        if c.withheld:
            out["oscillation_withheld"] = {name: why for name, why in c.withheld}
        return out

    def to_dataframe(self) -> pd.DataFrame:
        """One row per recording (``oscillation.csv``)."""
        from .oscillation import oscillation_table

        return oscillation_table(self.recordings)

    def plot(self, name=None, *, title="", ax=None, spectrum_ax=None):
        """The trace of recording ``name`` (default: the first) with its fit and spectral
        density (paper Fig. 6), on the axes when given."""
        from .oscillation import plot_oscillation
        from .text import plain

        name = next(iter(self.traces)) if name is None else name
        tr = self.traces[name]
        # the label holds a column name from the user's file: never mathtext
        return plot_oscillation(
            tr["t"], tr["y"], tr["fit"], y_label=plain(tr["label"]), y_scale=1.0, title=title,
            ax=ax, spectrum_ax=spectrum_ax,
        )  # fmt: skip

    def _summary(self):
        k = Estimate(self.kappa.kappa_J_m, self.kappa.kappa_stderr_J_m)
        return f"κ = {k} J·m from {len(self.recordings)} recording(s)"

    def _rows(self):
        k = Estimate(self.kappa.kappa_J_m, self.kappa.kappa_stderr_J_m)
        rows = [("κ (J·m)", str(k)), ("recordings", str(len(self.recordings)))]
        rows += [(f"f0 of {r.name} (Hz)", pm(r.f0_Hz, r.f0_stderr_Hz)) for r in self.recordings]
        return rows


@dataclass(frozen=True, repr=False)
class StretchingResult(_Inspectable):
    """The stretching stage: each log's fit, their summary, the reference shapes."""

    fits: tuple  # fiberlab.stretching.StretchingFit
    summary: object  # StretchingSummary
    shapes: tuple = field(repr=False)  # (x_m, zeta_m) of each reference photo's centerline

    @property
    def mu0(self) -> Estimate:
        """μ0 of the sample: the fibres combined by their errors and scatter
        (:func:`fiberlab.replicates.combine_replicates`; one fibre: its fit error)."""
        s = self.summary
        return Estimate(s.mu0_N, s.mu0_stderr_N)

    @property
    def kappa(self):
        return self.summary.kappa_estimate()

    def record(self) -> dict:
        """``mu0_N``, ``mu0_stderr_N``, ``stretching_method`` (how the fibres were
        combined), ``stretching_law`` (the law fitted: ``rod`` or ``paper``,
        :data:`fiberlab.theory.STRETCHING_LAWS`) and ``stretching_withheld`` (fibre → why
        its fit is no result)."""
        mu0, s = self.mu0, self.summary
        out = {"mu0_N": mu0.value, "mu0_stderr_N": mu0.stderr, "stretching_method": s.method}
        laws = sorted({f.law for f in self.fits})
        if laws:
            out["stretching_law"] = laws[0] if len(laws) == 1 else laws
        if s.withheld:
            out["stretching_withheld"] = {name: why for name, why in s.withheld}
        return out

    def to_dataframe(self) -> pd.DataFrame:
        """One row per fiber (``stretching.csv``)."""
        from .stretching import stretching_table

        return stretching_table(self.fits)

    def plot(self, *, title="", ax=None):
        """The stretching curves with their fits (paper Fig. 8), on ``ax`` when given."""
        from .stretching import plot_stretching

        return plot_stretching(list(self.fits), title=title, ax=ax)

    def _summary(self):
        k = self.kappa
        return (
            f"κ = {Estimate(k.kappa_J_m, k.kappa_stderr_J_m)} J·m, μ0 = {self.mu0} N "
            f"from {len(self.fits)} fiber(s)"
        )

    def _rows(self):
        k = self.kappa
        return [
            ("κ (J·m)", str(Estimate(k.kappa_J_m, k.kappa_stderr_J_m))),
            ("μ0 (N)", str(self.mu0)),
            ("fibers", str(len(self.fits))),
        ]


@dataclass(frozen=True, repr=False)
class KappaResult(_Inspectable):
    """The κ handed to the compression analysis, its error and where it came from
    (``"oscillation"``, ``"stretching"`` or ``"config"``)."""

    kappa_J_m: float
    kappa_stderr_J_m: float
    source: str
    messages: tuple = ()

    def record(self) -> dict:
        """``kappa_J_m``, ``kappa_stderr_J_m``, ``kappa_source``."""
        return {
            "kappa_J_m": self.kappa_J_m,
            "kappa_stderr_J_m": self.kappa_stderr_J_m,
            "kappa_source": self.source,
        }

    def _summary(self):
        return f"κ = {Estimate(self.kappa_J_m, self.kappa_stderr_J_m)} J·m from {self.source}"

    def _rows(self):
        return [
            ("κ (J·m)", str(Estimate(self.kappa_J_m, self.kappa_stderr_J_m))),
            ("source", self.source),
            *(("message", m) for m in self.messages),
        ]


@dataclass(frozen=True)
class CycleFit:
    """One loading ramp of a cyclic log, fitted on its own (``[compression] cycle = "all"``)."""

    cycle: int
    lines: tuple  # first and last line of the ramp in the file
    hysteresis: float
    D0_m: float | None = None
    phi_exp: float | None = None
    phi_exp_fit_stderr: float | None = None
    error: str | None = None

    def record(self) -> dict:
        out = {"cycle": self.cycle, "hysteresis": self.hysteresis, "lines": list(self.lines)}
        if self.D0_m is not None:
            out["D0_m"] = self.D0_m
        if self.phi_exp is not None:
            out["phi_exp"] = self.phi_exp
            out["phi_exp_fit_stderr"] = self.phi_exp_fit_stderr
        if self.error is not None:
            out["error"] = self.error
        return out


@dataclass(frozen=True)
class CompressionReplicate:
    """One compression log (or one record of a file of several) of a sample: its fit and,
    with the theory, its own Φ_exp budget (None where its Φ_exp is withheld)."""

    label: str  # file name, with the record ("sheet 'cotton-2'") for a file of several
    fit: object  # fiberlab.compression.CompressionFit
    budget: PhiBudget | None
    rows_used: tuple  # first and last line of the ramp fitted

    def record(self) -> dict:
        f = self.fit
        out = {"log": self.label, "D0_m": f.D0_m, "rows_used": list(self.rows_used)}
        if f.withheld is not None:
            out["phi_exp_withheld"] = f.withheld
        elif self.budget is not None:
            out.update(phi_exp=self.budget.phi_exp, phi_exp_stderr=self.budget.stderr,
                       phi_exp_stderr_parts=dict(self.budget.parts))  # fmt: skip
        return out


@dataclass(frozen=True, repr=False)
class CompressionResult(_Inspectable):
    """The compression stage: the fit (P(D), D0, peer laws; P_self and Φ_exp when the
    theory could be built), Φ_exp's error budget, the log used and its cycles.

    ``theory_missing`` says why P_self/Φ_exp were not computed (None: they were).
    """

    fit: object  # fiberlab.compression.CompressionFit
    log: object = field(repr=False)  # the CompressionLog ramp that was fitted
    n_cycles: int
    theory_missing: str | None = None
    budget: PhiBudget | None = None
    cycles: tuple = ()  # CycleFit, with cycle = "all"
    fiber_count_stderr: float = 0.0
    rho_stderr_per_m: float | None = None
    #: every log (record) of the sample, ``fit``/``log`` being the first that gave a Φ_exp
    replicates: tuple = ()  # CompressionReplicate
    #: how several logs' Φ_exp were combined (fiberlab.compression.CombinedPhi); None: one log
    combined: object | None = None
    #: why P_self/Φ_exp are outside their model's range for this sample's fibers (the shapes'
    #: small-slope check, fiberlab.intrinsic.SlopeCheck.flag); None: inside
    model_flag: str | None = None

    @property
    def geometry(self):
        return self.fit.geometry

    @property
    def rows_used(self) -> tuple:
        return int(self.log.lines.min()), int(self.log.lines.max())

    @property
    def phi_exp(self) -> Estimate | None:
        """Φ_exp ± its whole error budget, or None without the theory."""
        if self.budget is None:
            return None
        return Estimate(self.budget.phi_exp, self.budget.stderr)

    def record(self) -> dict:
        """``rho_per_m``, ``fiber_count``, ``planes_count``, ``d0_m``, ``D0_m``,
        ``D0_detected``, ``compression_cycles_in_log``, ``compression_rows_used``,
        ``peer_laws`` (name → params, stderr, aic, ``rms_log_residual``, or ``withheld``: why
        the law's fit is no result); ``phi_exp_withheld`` (why the Φ_exp fit is no result);
        with several logs ``compression_replicates`` (each log's record) and
        ``phi_exp_combination`` (``method``, ``tau``, ``chi2_reduced``, ``disagreeing``: log →
        its distance in σ, ``excluded``: log → why); with the theory ``phi_exp``,
        ``phi_exp_stderr``, ``phi_exp_stderr_parts``, ``wavelength_m``,
        ``p_self_k_max_per_m``, ``p_self_n_modes``, ``compression_aic``,
        ``compression_rms_log_residual``, ``phi_exp_model_flag`` (only when the fibers are
        outside the small-slope model); ``compression_cycles`` with cycle = "all";
        ``fiber_count_stderr``/``rho_stderr_per_m`` when N came from the stack mass."""
        f, g = self.fit, self.fit.geometry
        out = {
            "rho_per_m": g.rho_per_m,
            "fiber_count": g.fiber_count,
            "planes_count": g.planes_count,
            "d0_m": f.d0_m,
            "D0_m": f.D0_m,
            "D0_detected": f.D0_detected,
            "compression_cycles_in_log": self.n_cycles,
            "compression_rows_used": list(self.rows_used),
            "peer_laws": {
                p.name: (
                    {"withheld": p.withheld}
                    if p.withheld is not None
                    else {"params": p.params, "stderr": p.stderr, "aic": p.aic,
                          "rms_log_residual": p.rms_log_residual}
                )
                for p in f.peers
            },  # fmt: skip
        }
        if f.withheld is not None and self.combined is None:
            out["phi_exp_withheld"] = f.withheld
        if len(self.replicates) > 1:
            out["compression_replicates"] = [r.record() for r in self.replicates]
            if self.combined is not None:
                rep = self.combined.replicates
                out["phi_exp_combination"] = {
                    "method": rep.method, "tau": rep.tau, "chi2_reduced": rep.chi2_reduced,
                    "disagreeing": {lab: z for lab, z in rep.disagreeing},
                    "excluded": {lab: why for lab, why in self.combined.excluded},
                }  # fmt: skip
        if self.budget is not None:
            out.update(
                {
                    "phi_exp": self.budget.phi_exp,
                    "phi_exp_stderr": self.budget.stderr,
                    "phi_exp_stderr_parts": dict(self.budget.parts),
                    "wavelength_m": f.wavelength_m,
                    "p_self_k_max_per_m": f.k_max_per_m,
                    "p_self_n_modes": f.n_modes,
                    "compression_aic": f.aic,
                    "compression_rms_log_residual": f.rms_log_residual,
                }
            )
            if self.model_flag:
                out["phi_exp_model_flag"] = self.model_flag
        if self.cycles:
            out["compression_cycles"] = [c.record() for c in self.cycles]
        if self.fiber_count_stderr:
            out["fiber_count_stderr"] = self.fiber_count_stderr
            if self.rho_stderr_per_m is not None:
                out["rho_stderr_per_m"] = self.rho_stderr_per_m
        return out

    def to_dataframe(self) -> pd.DataFrame:
        """P(D) with the laws at every point of the ramp fitted (``compression.csv``)."""
        return self.fit.table.copy()

    def plot(self, *, title="", ax=None):
        """The stress curve with P_ref, P_self, P_tot and the peer laws (paper Figs. 10–11),
        on ``ax`` when given."""
        from .report.figures import compression_figure

        return compression_figure(self.fit, title=title, ax=ax, phi_exp=self.phi_exp)

    @property
    def D0(self) -> Estimate:
        """D0 ± its fit error (no error when D0 was given)."""
        return Estimate(self.fit.D0_m, self.fit.D0_stderr_m)

    def _summary(self):
        phi = f"Φ_exp = {self.phi_exp}" if self.phi_exp else f"no Φ_exp ({self.theory_missing})"
        return f"{phi}, D0 = {self.D0} m, {self.n_cycles} loading ramp(s)"

    def _rows(self):
        rows = [("Φ_exp", str(self.phi_exp) if self.phi_exp else f"– ({self.theory_missing})")]
        if self.budget is not None:
            # each part to the precision of an error (2 significant digits)
            parts = ", ".join(f"{k} {value_and_error(v, v)[1]}"
                              for k, v in self.budget.parts.items())  # fmt: skip
            rows.append(("Φ_exp error parts", parts))
        first, last = self.rows_used
        rows += [
            ("D0 (m)", str(self.D0)),
            ("ρ (1/m)", pm(self.geometry.rho_per_m, self.rho_stderr_per_m)),
            ("loading ramps in the log", str(self.n_cycles)),
            ("log lines fitted", f"{first}–{last}"),
        ]
        return rows


@dataclass(frozen=True, repr=False)
class RelaxationResult(_Inspectable):
    """The relaxation stage: each log's fits and, with a timed compression log, the check
    that the compression was fast enough for the sample's relaxation."""

    fits: tuple  # fiberlab.relaxation.RelaxationFit
    check: object | None = None  # StrainRateCheck

    def record(self) -> dict:
        """``relaxation`` (log name → law, params, params_stderr, aic, relaxed_at_20s,
        relaxed_at_end, duration_s; the parameters by :func:`relaxation_param_keys`;
        ``laws_withheld``: law → why its fit is no result; ``withheld`` instead of the law
        when no law is a result) and,
        with the check, ``compression_duration_s``, ``compression_strain_rate_per_s``,
        ``relaxation_over_compression``."""

        def law(f):
            return f.params[f.best]

        def entry(f):
            if f.withheld is not None:  # no law is a result: no numbers, the reason
                return {"withheld": f.withheld, "relaxed_at_20s": f.relaxed_at_20s,
                        "relaxed_at_end": f.relaxed_at_end, "duration_s": f.duration_s}  # fmt: skip
            out = {
                "law": f.best,
                "params": relaxation_param_keys({k: v for k, (v, _) in law(f).items()}),
                "params_stderr": relaxation_param_keys({k: e for k, (_, e) in law(f).items()}),
                "aic": f.aic,
                "relaxed_at_20s": f.relaxed_at_20s,
                "relaxed_at_end": f.relaxed_at_end,
                "duration_s": f.duration_s,
            }
            if f.law_withheld:
                out["laws_withheld"] = dict(f.law_withheld)
            return out

        out = {"relaxation": {f.name: entry(f) for f in self.fits}}
        if self.check is not None:
            c = self.check
            out["compression_duration_s"] = c.duration_s
            out["compression_strain_rate_per_s"] = c.strain_rate_per_s
            out["relaxation_over_compression"] = c.predicted_relaxation
        return out

    def to_dataframe(self) -> pd.DataFrame:
        """One row per log: the best law, its AIC and the relaxed fractions."""
        rows = self.record()["relaxation"]
        return pd.DataFrame([{"log": name, **{k: v for k, v in r.items()
                                              if not isinstance(v, dict)}}
                             for name, r in rows.items()])  # fmt: skip

    def plot(self, *, title="", ax=None):
        """P(t)/P(t0) with both fitted laws, on ``ax`` when given."""
        from .report.figures import relaxation_figure

        return relaxation_figure(list(self.fits), title=title, ax=ax)

    def _summary(self):
        return ", ".join(f"{f.name}: {f.best}, τ = {_tau(f)} s" for f in self.fits)

    def _rows(self):
        rows = []
        for f in self.fits:
            rows.append((f"{f.name}: law", f"{f.best} (lowest AIC)"))
            rows.append((f"{f.name}: τ (s)", str(_tau(f))))
            rows.append((f"{f.name}: relaxed at the end", f"{100 * f.relaxed_at_end:.1f} % after "
                         f"{f.duration_s:.3g} s"))  # fmt: skip
        if self.check is not None:
            c = self.check
            rows.append(("relaxation over the compression",
                         f"{100 * c.predicted_relaxation:.1f} % in {c.duration_s:.3g} s"))
        return rows


#: results.json names of the relaxation laws' parameters that have a unit (the others, ``a``,
#: ``p_inf``, ``beta``, are dimensionless and keep the law's symbol): the naming rule of
#: docs/results.md puts the unit last.
RELAXATION_UNIT_KEYS = {"tau": "tau_s"}
#: old results.json names still written beside the new ones, until the next release
RELAXATION_DEPRECATED_KEYS = ("tau",)


def relaxation_param_keys(values: dict) -> dict:
    """A law's parameters (named after its symbols, as :class:`fiberlab.relaxation.RelaxationFit`
    holds them) under their results.json names: ``tau`` → ``tau_s`` (τ in s), in the law's
    order, with the deprecated ``tau`` repeated last."""
    out = {RELAXATION_UNIT_KEYS.get(k, k): v for k, v in values.items()}
    out.update({k: values[k] for k in RELAXATION_DEPRECATED_KEYS if k in values})
    return out


def _tau(fit) -> Estimate:
    """τ (s) of a relaxation fit's best law (both laws have one)."""
    value, stderr = fit.params[fit.best]["tau"]
    return Estimate(value, stderr)


#: How each stage's result becomes its part of results.json, in stage order.
RECORDERS = {
    "weighing": weighing_record,
    "shapes": lambda r: r.record(),
    "oscillation": lambda r: r.record(),
    "stretching": lambda r: r.record(),
    "kappa": lambda r: r.record(),
    "compression": lambda r: r.record(),
    "relaxation": lambda r: r.record(),
}

