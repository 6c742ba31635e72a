"""Golden results.json of the committed demo (``sample_images``, ``--quality standard``).

Two checks of one in-process run (conftest's session fixture ``demo_standard``, ~15 s):

* **golden** — the run's results.json against ``tests/data/demo_results_golden.json``: the
  sample names, each sample's set of results.json keys and its status exactly, the set of
  skipped stages exactly, and the numbers that matter (α, κ, Φ_exp, D0, ρ, μ0, f0, …) to
  ``GOLDEN_RTOL``. A key added or lost, a status or a number that moved fails and says which.
* **truth** — the recovered values against each sample's ``truth.json`` (the values the demo
  was generated from), at 1.5× the errors measured when the table below was written.

Determinism (measured on the 2-core dev machine, numpy 2.4.6, scipy 1.17.1, OpenBLAS 0.3.31):
two in-process runs, and an in-process run vs one with ``jobs=2`` (worker processes), write
byte-identical results.json. ``OPENBLAS_NUM_THREADS=1`` (vs the default, a thread per core)
moves PP1's stretching fit and what follows from it: κ's stderr by 1.4e-8 relative, Φ_exp's
by 1.1e-9, κ, Φ_exp and D0 by ≤ 2.6e-10; every other sample and value is bit-identical (the
bootstraps use fixed seeds). ``GOLDEN_RTOL = 1e-6`` is 70× that noise and 66× below the
tightest truth tolerance (6.6e-5).

Regenerating the golden file (``python tests/test_golden.py --regenerate``) is legitimate
only when a change is *meant* to alter results.json: a key added, renamed with its
deprecation alias, or removed on purpose; a deliberate change of method; or a dependency
upgrade that moves the last digits. Say which in the commit, and check that
``test_demo_recovers_its_truth`` still passes unchanged — it is not regenerated; its
tolerances are edited by hand, with the newly measured errors, only when a deliberate change
of method moves them. Never regenerate to make a refactoring pass: a refactoring keeps
results.json as it is.
"""

import json
import math
import sys
from pathlib import Path

import pytest
from helpers import DEMO, ROOT, run_demo

GOLDEN = Path(__file__).resolve().parent / "data" / "demo_results_golden.json"
QUALITY = "standard"
GOLDEN_RTOL = 1e-6

#: the numbers kept in the golden file (those present in a sample's results.json)
GOLDEN_VALUES = (
    "alpha",
    "alpha_stderr",
    "alpha_verdict",
    "n_fibers",
    "zeta_rms_m",
    "kappa_J_m",
    "kappa_stderr_J_m",
    "kappa_source",
    "mu0_N",
    "mu0_stderr_N",
    "f0_Hz",
    "rho_per_m",
    "fiber_count",
    "d0_m",
    "D0_m",
    "phi_exp",
    "phi_exp_stderr",
)


def summarize(doc: dict) -> dict:
    """What the golden file keeps of a results.json."""
    samples = {}
    for name, s in sorted(doc["samples"].items()):
        values = {k: s[k] for k in GOLDEN_VALUES if k in s}
        for log, r in sorted(s.get("relaxation", {}).items()):
            values[f"relaxation[{log}]"] = {"law": r["law"], "params": r["params"]}
        samples[name] = {
            "status": s["status"],
            "skipped": sorted(s["skipped"]),
            "keys": sorted(s),
            "values": values,
        }
    return {"quality": QUALITY, "results_json_keys": sorted(doc), "samples": samples}


@pytest.fixture(scope="session")
def demo_doc(demo_standard):
    return demo_standard.doc


@pytest.fixture(scope="session")
def golden():
    if not GOLDEN.exists():
        pytest.fail(f"{GOLDEN} missing: python tests/test_golden.py --regenerate")
    return json.loads(GOLDEN.read_text(encoding="utf-8"))


def test_sample_names_and_top_level_keys(demo_doc, golden):
    got = summarize(demo_doc)
    assert sorted(got["samples"]) == sorted(golden["samples"])
    assert got["results_json_keys"] == golden["results_json_keys"]


def test_results_json_keys_are_the_golden_ones(demo_doc, golden):
    got = summarize(demo_doc)["samples"]
    problems = []
    for name, want in golden["samples"].items():
        keys = set(got[name]["keys"])
        lost, added = sorted(set(want["keys"]) - keys), sorted(keys - set(want["keys"]))
        if lost:
            problems.append(f"{name}: results.json lost {lost}")
        if added:
            problems.append(f"{name}: results.json gained {added}")
    assert not problems, "; ".join(problems)


def test_statuses_and_skipped_stages(demo_doc, golden):
    got = summarize(demo_doc)["samples"]
    for name, want in golden["samples"].items():
        assert got[name]["status"] == want["status"], name
        assert got[name]["skipped"] == want["skipped"], name


def _mismatches(got, want, where):
    """Differences of ``got`` from ``want``: floats to GOLDEN_RTOL, everything else exactly."""
    if isinstance(want, dict):
        if not isinstance(got, dict) or set(got) != set(want):
            return [f"{where}: {got!r} != {want!r}"]
        return [m for k in want for m in _mismatches(got[k], want[k], f"{where}.{k}")]
    if isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            return [f"{where}: {got!r} != {want!r}"]
        pairs = enumerate(zip(got, want, strict=True))
        return [m for i, (g, w) in pairs for m in _mismatches(g, w, f"{where}[{i}]")]
    if isinstance(want, float) and isinstance(got, (int, float)) and not isinstance(got, bool):
        if math.isclose(got, want, rel_tol=GOLDEN_RTOL, abs_tol=0.0):
            return []
        return [f"{where}: {got!r} != {want!r} (rel {abs(got - want) / abs(want):.2e})"]
    if type(got) is not type(want) or got != want:
        return [f"{where}: {got!r} != {want!r}"]
    return []


def test_numbers_match_the_golden_file(demo_doc, golden):
    got = summarize(demo_doc)["samples"]
    problems = []
    for name, want in golden["samples"].items():
        problems += _mismatches(got[name]["values"], want["values"], name)
    assert not problems, "\n".join(problems)


#: |recovered − truth| allowed per sample: 1.5× the error measured at --quality standard with
#: ``python tests/test_golden.py --errors`` (the measured error is the comment). α absolute,
#: everything else relative; f0 the worst of the recordings.
TRUTH_TOLERANCE = {
    "PP1": {
        "alpha": 0.02,  # -0.0129
        "kappa_J_m": 0.035,  # -2.31 % (stretching, the rod law: fibres 7.11 ± 0.55, 7.40 ± 0.67)
        "phi_exp": 0.017,  # +1.09 %
        "D0_m": 0.012,  # +0.778 %
        "mu0_N": 0.0015,  # +0.0952 %
        "fiber_count": 0.0067,  # +0.445 % (from the weighing)
        "relaxation.p_inf": 0.00034,  # -0.0226 %
        "relaxation.tau": 0.0053,  # +0.351 %
        "relaxation.beta": 0.000066,  # +0.0044 %
    },
    "SW1": {
        "alpha": 0.066,  # -0.0435
        "kappa_J_m": 0.00013,  # +0.0089 % (oscillation, the sag corrected)
        "phi_exp": 0.029,  # -1.93 %
        "D0_m": 0.00012,  # +0.0079 %
        "f0_Hz": 0.000095,  # +0.0060 % (the largest of the three recordings)
        "relaxation.a": 0.0015,  # -0.098 %
        "relaxation.tau": 0.013,  # -0.844 %
    },
    "DEN": {
        "alpha": 0.067,  # -0.0327
        "kappa_J_m": 0.0,  # 0 (κ from sample.toml, passed through)
        "phi_exp": 0.016,  # -1.07 %
        "D0_m": 0.013,  # -0.810 %
    },
}


def truth_errors(doc: dict) -> dict:
    """Recovered minus truth for every sample with a truth.json (α absolute, others relative)."""
    errors = {}
    for name in TRUTH_TOLERANCE:
        truth = json.loads((DEMO / name / "truth.json").read_text(encoding="utf-8"))
        s = doc["samples"][name]
        e = {"alpha": s["alpha"] - truth["alpha"]}
        for key in ("kappa_J_m", "phi_exp", "D0_m", "mu0_N", "fiber_count"):
            if key in truth:
                e[key] = s[key] / truth[key] - 1
        if "f0_Hz" in truth:  # the recordings are analysed in the order of their file names
            f0 = dict(zip(sorted(truth["f0_Hz"]), s["f0_Hz"], strict=True))
            e["f0_Hz"] = max((f0[n] / truth["f0_Hz"][n] - 1 for n in f0), key=abs)
        if "relaxation" in truth:
            (fit,) = s["relaxation"].values()
            e["relaxation.law"] = fit["law"] == truth["relaxation"]["law"]
            for key, value in truth["relaxation"]["params"].items():
                e[f"relaxation.{key}"] = fit["params"][key] / value - 1
        errors[name] = e
    return errors


def test_demo_recovers_its_truth(demo_doc):
    errors = truth_errors(demo_doc)
    problems = []
    for name, tolerances in TRUTH_TOLERANCE.items():
        e = errors[name]
        if e.pop("relaxation.law", True) is not True:
            problems.append(f"{name}: relaxation law not recovered")
        assert set(e) == set(tolerances), name
        for key, tol in tolerances.items():
            if not abs(e[key]) <= tol:
                problems.append(f"{name} {key}: error {e[key]:+.3g}, allowed ±{tol:g}")
    assert not problems, "; ".join(problems)


if __name__ == "__main__":
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--regenerate", action="store_true", help=f"rewrite {GOLDEN.name}")
    ap.add_argument("--errors", action="store_true", help="print the errors against truth.json")
    args = ap.parse_args()
    if not (args.regenerate or args.errors):
        ap.error("nothing to do: --regenerate and/or --errors (the tests run under pytest)")
    with tempfile.TemporaryDirectory() as tmp:
        _, _, doc = run_demo(tmp, quality=QUALITY)
    if args.errors:
        for name, e in truth_errors(doc).items():
            for key, v in e.items():
                print(f"{name:4s} {key:20s} {v if isinstance(v, bool) else f'{v:+.4e}'}")
    if args.regenerate:
        GOLDEN.parent.mkdir(exist_ok=True)
        text = json.dumps(summarize(doc), indent=1, ensure_ascii=False, sort_keys=True)
        GOLDEN.write_text(text + "\n", encoding="utf-8")
        print(f"wrote {GOLDEN.relative_to(ROOT)}", file=sys.stderr)
