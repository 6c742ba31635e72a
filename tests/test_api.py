"""The flat public API of ``fiberlab``: every name resolves, lazily (PEP 562)."""

import importlib
import subprocess
import sys

import pytest

import fiberlab


def test_every_public_name_resolves_to_its_module_object():
    assert fiberlab.__all__[0] == "__version__" and isinstance(fiberlab.__version__, str)
    for name in fiberlab.__all__[1:]:
        module = importlib.import_module(f"fiberlab.{fiberlab._API[name]}")
        assert getattr(fiberlab, name) is getattr(module, name), name
    assert set(fiberlab.__all__) <= set(dir(fiberlab))
    assert "fit_alpha" not in fiberlab.__all__  # the one α fit is fit_spectrum
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        fiberlab.no_such_name  # noqa: B018
    with pytest.raises(AttributeError):
        fiberlab._private  # noqa: B018
    # submodules stay reachable as attributes, as with the eager imports
    assert fiberlab.shapes.fit_spectrum is fiberlab.fit_spectrum


def _modules_after(statement):
    code = f"import sys; {statement}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


@pytest.mark.parametrize(
    "statement", ["import fiberlab", "import fiberlab.theory", "import fiberlab.cli"]
)
def test_importing_one_module_does_not_load_every_stage(statement):
    loaded = _modules_after(statement)
    heavy = {"lmfit", "cv2", "skimage", "pandas", "matplotlib", "pint", "fiberlab.pipeline"}
    assert not heavy & loaded, heavy & loaded
