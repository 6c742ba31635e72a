"""A steel-wool-like sample whose fibers are steep: measured, with the model flagged (issue 32).

Before, every fiber above |ζ0'| = 0.5 was refused and the sample had no α and no Φ_exp.
"""

import json

import pytest

from fiberlab.pipeline import analyse_sample
from fiberlab.synth.demo import DEMO_SAMPLES, make_demo


@pytest.fixture(scope="module")
def steep(tmp_path_factory):
    recipe = dict(DEMO_SAMPLES["SW1"], slope_rms=0.35, mechanics=(), relaxation=None,
                  n_images=4, fibers_per_image=2)  # fmt: skip
    out = make_demo(tmp_path_factory.mktemp("steep"), samples={"SWS": recipe},
                    image_shape=(700, 1150))  # fmt: skip
    truth = json.loads((out / "SWS" / "truth.json").read_text())
    return analyse_sample(out / "SWS"), truth


def test_steep_fibers_give_alpha_spectrum_and_a_flagged_phi_exp(steep):
    res, truth = steep
    assert res.status == "ok", res.errors
    sh = res.shapes
    assert sh.max_slope > 1.0 and sh.n_fibers == 8
    assert abs(sh.alpha.value - truth["alpha"]) < 3 * sh.alpha.stderr
    assert abs(sh.alpha_intrinsic.value - truth["alpha"]) < 3 * sh.alpha_intrinsic.stderr
    assert sh.slope_check.energy_ratio < 0.95 and sh.small_slope_flag
    phi = res.compression.phi_exp
    assert abs(phi.value - truth["phi_exp"]) < 3 * phi.stderr
    assert res.compression.model_flag == sh.small_slope_flag
    values = res.values
    assert values["phi_exp_model_flag"].startswith("outside the small-slope model")
    assert any(w.startswith("shapes: outside the small-slope model") for w in res.warnings)
