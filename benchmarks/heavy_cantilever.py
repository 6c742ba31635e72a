"""Heavy cantilever: the sag model against an independent discretised rod, its small-γ
coefficient, the threshold at which fiberlab corrects κ, and where the model is refused.

    python benchmarks/heavy_cantilever.py            (≈ 1–2 min on one core)

Prints, each measured here:

1. the small-γ coefficient c of Δf/f = c γ² (horizontal clamp), from the model at small γ
   (physics.md's 0.0093);
2. the threshold: the γ at which the model moves κ by SAG_CORRECTION_THRESHOLD (1e-4), for
   a horizontal clamp and others;
3. the comparison table: γ, κ_true, κ inverted by the model from an f0 made by the
   independent chain (links with bending springs: energy minimisation and ``eigh``), the
   chain's Ω with its error and the model's, the plain law's error, the propagation factor
   d ln κ/d ln f0 and the κ change for a clamp 1° off;
4. other clamp angles against the chain;
5. large γ: γ_plain(γ) approaching the hanging chain's 8.5506 and the γ at which
   d ln κ/d ln f0 reaches MAX_KAPPA_AMPLIFICATION (refused beyond);
6. the demo's SW1 and the real ruler recording of ../shared/realdata.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import brentq

from fiberlab import heavy_cantilever as hc
from fiberlab.oscillation import SAG_CORRECTION_THRESHOLD

G = 9.80665
MU, KAPPA = 2e-5, 1e-7  # the table's cantilever (γ is set by its length)


def length_for(gamma):
    return (gamma * KAPPA / (MU * G)) ** (1.0 / 3.0)


def f0_of(omega, L):
    return omega / (2.0 * np.pi) * np.sqrt(KAPPA / (MU * L**4))


def small_gamma():
    print("1. small-γ coefficient, horizontal clamp: (Ω/β₁² − 1)/γ²")
    rows = []
    for gam in (0.003, 0.01, 0.03, 0.1, 0.3):
        c = (hc.frequency_factor(gam).omega / hc.BETA1_SQUARED - 1.0) / gam**2
        rows.append((gam, c))
        print(f"   γ = {gam:<6g} c = {c:.8f}")
    # c(γ) = c0 + c1 γ²: from the two smallest
    (g1, c1), (g2, c2) = rows[0], rows[1]
    c0 = c1 - (c2 - c1) / (g2**2 - g1**2) * g1**2
    print(f"   c(γ → 0) = {c0:.7f}  (SMALL_GAMMA_COEFFICIENT = {hc.SMALL_GAMMA_COEFFICIENT}; "
          f"physics.md 0.0093); κ correction 2c = {2 * c0:.6f}")  # fmt: skip
    chain = hc.chain_frequency_factor(0.3, n_links=400)[0] / hc.BETA1_SQUARED - 1.0
    print(f"   chain at γ = 0.3: Δf/f = {chain:.6e}, model {rows[-1][1] * 0.09:.6e}")


def threshold():
    print(f"\n2. threshold: the γ where the model moves κ by {SAG_CORRECTION_THRESHOLD:g}")
    for deg in (0.0, -90.0, -45.0, 45.0, 90.0):
        a = np.radians(deg)

        def excess(gam, a=a):
            moved = abs(hc.frequency_factor(gam, clamp_angle_rad=a).ratio - 1.0)
            return moved - SAG_CORRECTION_THRESHOLD

        gt = brentq(excess, 1e-7, 1.0, xtol=1e-10)
        print(f"   clamp {deg:+5.0f}°: γ = {gt:.4g}")


def comparison():
    print("\n3. inversion of an f0 made by the independent chain (horizontal clamp, "
          f"μ = {MU:g} kg/m, κ_true = {KAPPA:g} J·m; chain 200 + 400 links, "
          "Richardson)")  # fmt: skip
    print("   | γ | κ_true (J·m) | κ inverted (J·m) | κ inv/κ_true − 1 | Ω chain | Ω model | "
          "Ω model/chain − 1 | plain κ/κ_true − 1 | d ln κ/d ln f0 | κ change, clamp 1° off | "
          "model's numerical error of κ | s per inversion | refused |")
    print("   |---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for gam in (0.1, 0.3, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 90.0):
        om_c, err_c = hc.chain_frequency_factor(gam)
        om_m = hc.frequency_factor(gam)
        L = length_for(gam)
        t = time.perf_counter()
        inv = hc.invert_frequency(f0_of(om_c, L), linear_density_kg_per_m=MU, length_m=L)
        dt = time.perf_counter() - t
        print(f"   | {gam:g} | {KAPPA:.6g} | {inv.kappa_J_m:.8g} | "
              f"{inv.kappa_J_m / KAPPA - 1:+.2e} | {om_c:.7f} ± {err_c:.1e} | "
              f"{om_m.omega:.9f} | {om_m.omega / om_c - 1:+.1e} | "
              f"{inv.kappa_plain_J_m / KAPPA - 1:+.4f} | {inv.d_ln_kappa_d_ln_f0:.3f} | "
              f"{inv.clamp_sensitivity:.2e} | {inv.model_rel_error:.1e} | {dt:.2f} | "
              f"{inv.refused or '–'} |")  # fmt: skip


def angles():
    print("\n4. other clamp angles (γ = 1, 5): model against the chain, and the inversion")
    for gam in (1.0, 5.0):
        for deg in (-90.0, -45.0, 30.0, 60.0, 90.0):
            a = np.radians(deg)
            om_c, err_c = hc.chain_frequency_factor(gam, clamp_angle_rad=a)
            om_m = hc.frequency_factor(gam, clamp_angle_rad=a).omega
            L = length_for(gam)
            inv = hc.invert_frequency(f0_of(om_c, L), linear_density_kg_per_m=MU, length_m=L,
                                      clamp_angle_rad=a)  # fmt: skip
            print(f"   γ = {gam:g}, clamp {deg:+4.0f}°: Ω chain {om_c:.6f} ± {err_c:.0e}, model "
                  f"{om_m:.6f} ({om_m / om_c - 1:+.1e}); plain κ/κ − 1 = "
                  f"{inv.kappa_plain_J_m / KAPPA - 1:+.4f}; inverted κ/κ_true − 1 = "
                  f"{inv.kappa_J_m / KAPPA - 1:+.1e}; refused: {inv.refused or '–'}")  # fmt: skip
    print("   monotone residual (one root) for clamps at or below the horizontal, "
          "γ = 1e-2 … 1e4 on 80 points:", end="")
    u = np.linspace(np.log(1e-2), np.log(1e4), 80)
    for deg in (0.0, -30.0, -60.0, -90.0):
        h = [hc._residual(x, 0.0, np.radians(deg)) for x in u]
        print(f" {deg:+.0f}°: {bool(np.all(np.diff(h) > 0))}", end="")
    print()


def large_gamma():
    print("\n5. large γ, horizontal clamp: γ_plain = γ (β₁²/Ω)² → "
          f"{hc.PLAIN_GAMMA_LIMIT:.4f} (hanging chain), Ω/√γ → {hc.HANGING_CHAIN_FACTOR:.4f}")
    for gam in (10.0, 100.0, 1000.0, 1e4):
        om = hc.frequency_factor(gam).omega
        print(f"   γ = {gam:<7g} γ_plain = {gam * (hc.BETA1_SQUARED / om) ** 2:.4f}  "
              f"Ω/√γ = {om / np.sqrt(gam):.4f}")

    def amp(gam):
        L = length_for(gam)
        inv = hc.invert_frequency(f0_of(hc.frequency_factor(gam).omega, L),
                                  linear_density_kg_per_m=MU, length_m=L, clamp_check=False)
        return inv.d_ln_kappa_d_ln_f0 - hc.MAX_KAPPA_AMPLIFICATION  # fmt: skip

    g_amp = brentq(amp, 20.0, 300.0, xtol=1e-3)
    print(f"   d ln κ/d ln f0 = {hc.MAX_KAPPA_AMPLIFICATION:g} at γ = {g_amp:.1f} "
          f"(γ_plain = {g_amp * (hc.BETA1_SQUARED / hc.frequency_factor(g_amp).omega) ** 2:.3f}): "
          "refused beyond")  # fmt: skip


def samples():
    print("\n6. recordings")
    sw1 = {"50 mm": (0.050, 17.207525962144935), "60 mm": (0.060, 11.948876623792968)}
    for name, (L, f0) in sw1.items():
        inv = hc.invert_frequency(f0, linear_density_kg_per_m=2.2e-5, length_m=L)
        print(f"   demo SW1 {name} (f0 {f0:.4f} Hz, μ = 22 mg/m): γ = {inv.gamma:.4f}, plain κ "
              f"{inv.kappa_plain_J_m:.6g}, model κ {inv.kappa_J_m:.6g} "
              f"({-inv.correction / (1 + inv.correction):+.3e})")  # fmt: skip
    f0, L, mu = 21.60473, 0.25, 0.157  # the Arduino ruler: fiberlab run's f0, README's μ and L
    inv = hc.invert_frequency(f0, linear_density_kg_per_m=mu, length_m=L)
    print(f"   real ruler (f0 {f0} Hz, μ = 157 g/m, L = 250 mm): γ = {inv.gamma:.5f}, plain κ "
          f"{inv.kappa_plain_J_m:.6g} J·m, model κ {inv.kappa_J_m:.6g} J·m "
          f"({-inv.correction / (1 + inv.correction):+.2e}; below the threshold the plain κ is "
          "kept)")  # fmt: skip


if __name__ == "__main__":
    t0 = time.perf_counter()
    small_gamma()
    threshold()
    comparison()
    angles()
    large_gamma()
    samples()
    print(f"\n({time.perf_counter() - t0:.0f} s)")
