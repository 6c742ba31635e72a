"""One pint registry for the whole package."""

from fiberlab import config, units


def test_one_registry_built_once_and_shared_by_config():
    reg = units.registry()
    assert units.registry() is reg
    assert config._ureg() is reg
    assert config.unit_factor("ug/cm", "kg/m") == reg.Quantity(1.0, "ug/cm").to("kg/m").magnitude
