"""Weighing → μ, N, 𝒩, ρ with propagated errors (known answers on synthetic weighings)."""

import numpy as np
import pytest

from fiberlab.errors import InputError
from fiberlab.masses import read_masses, weighing_result


def _write(tmp_path, text, name="masses.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_known_answer_with_propagation(tmp_path):
    rng = np.random.default_rng(0)
    mu_true, n = 7e-6, 400
    mu = mu_true * (1 + 0.05 * rng.standard_normal(n))
    L = 0.2 * np.ones(n)
    text = "mass_mg,length_mm\n" + "\n".join(
        f"{m * 1e6:.8g},{x * 1e3:g}" for m, x in zip(mu * L, L, strict=True)
    )
    w = weighing_result(
        read_masses(_write(tmp_path, text)),
        stack_mass_kg=1.26e-3,
        stack_mass_stderr_kg=1e-5,
        fiber_length_m=0.2,
        Ly_m=0.012,
    )
    assert w.linear_density_kg_per_m == pytest.approx(mu.mean(), rel=1e-6)
    assert w.linear_density_sd_kg_per_m == pytest.approx(mu.std(ddof=1), rel=1e-6)
    assert w.linear_density_stderr_kg_per_m == pytest.approx(mu.std(ddof=1) / np.sqrt(n), rel=1e-6)
    N = 1.26e-3 / (mu.mean() * 0.2)
    assert w.fiber_count == pytest.approx(N, rel=1e-7)  # masses written to 8 digits
    # first-order propagation: (σN/N)² = (σM/M)² + (σμ/μ)²
    rel = np.hypot(1e-5 / 1.26e-3, w.linear_density_stderr_kg_per_m / w.linear_density_kg_per_m)
    assert w.fiber_count_stderr == pytest.approx(N * rel, rel=1e-6)
    assert w.planes_count == pytest.approx(np.sqrt(N))
    assert w.planes_count_stderr == pytest.approx(0.5 * np.sqrt(N) * rel, rel=1e-6)
    assert w.rho_per_m == pytest.approx(np.sqrt(N) / 0.012)
    assert w.rho_stderr_per_m == pytest.approx(0.5 * np.sqrt(N) * rel / 0.012, rel=1e-6)


def test_units_from_header(tmp_path):
    w = read_masses(_write(tmp_path, "Mass (g),Length (cm)\n0.0014,20\n0.0015,20\n"))
    np.testing.assert_allclose(w.table["linear_density_kg_per_m"], [7e-6, 7.5e-6])


@pytest.mark.parametrize(
    "text,match",
    [
        ("mass_mg,length_mm\n1.4,200\n-1.4,200\n", "line 3: mass must be positive"),
        ("mass_mg,length_mm\n1.4,200\n1.4,0\n", "line 3: length must be positive"),
        ("mass_mg,length_mm\n1.4,200\n", "at least 2"),
        ("mass_mg,width_mm\n1.4,200\n1.3,200\n", "no length column"),
        ("mass_mg,length_mm\n1.4,200\nabc,200\n", "not a number"),
    ],
)
def test_bad_rows_name_file_and_line(tmp_path, text, match):
    with pytest.raises(InputError, match=match) as info:
        read_masses(_write(tmp_path, text))
    assert "masses.csv" in str(info.value)
