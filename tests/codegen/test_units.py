"""The one units table: units from the descriptors, one unit per name, used by the
generated README and the firmware headers alike."""

import pytest

from dcl_sym.codegen.units import SHARED_UNITS, unit_table
from dcl_sym.controllers import CONTROLLERS, Controller
from dcl_sym.controllers.closed_loop import PLANT_PARAM_NAMES, PLANT_STATE_NAMES, REF_NAMES
from dcl_sym.controllers.layout import PLANT_WHEEL_PARAMS
from dcl_sym.controllers.paper.gains import Gains
from dcl_sym.core.params import ROBOT_NAMES
from dcl_sym.core.reference import SIGNAL_NAMES
from tests.conftest import ROOT

GENERATED = ROOT / "generated"


def _stateful(name, state):
    return Controller(name, "a test law", "tests", Gains, state, lambda: None)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_state_entry_has_its_descriptors_unit(name):
    table = unit_table()
    for entry, unit in CONTROLLERS[name].state:
        assert table[entry] == unit, entry


def test_the_shared_units_are_those_of_the_shared_names():
    shared = {*PLANT_STATE_NAMES, *REF_NAMES, *SIGNAL_NAMES, *ROBOT_NAMES, *PLANT_PARAM_NAMES,
              *PLANT_WHEEL_PARAMS.names}
    assert set(SHARED_UNITS) == shared
    assert SHARED_UNITS["omega_r_ddot"] == "rad/s^3" and SHARED_UNITS["tau_max_l"] == "N m"


def test_a_controller_registered_later_brings_its_units(monkeypatch):
    monkeypatch.setitem(CONTROLLERS, "extra", _stateful("extra", (("int_e_s", "m s"),)))
    assert unit_table()["int_e_s"] == "m s"


@pytest.mark.parametrize("entry,unit", [("int_e_v", "rad"), ("theta", "m")])
def test_no_name_gets_two_units(monkeypatch, entry, unit):
    monkeypatch.setitem(CONTROLLERS, "clash", _stateful("clash", ((entry, unit),)))
    with pytest.raises(ValueError, match=rf"controller `clash`: state entry `{entry}` must "
                                         rf"have the unit it has elsewhere, \[.+\], got "
                                         rf"\[{unit}\]; give the entry another name"):
        unit_table()


@pytest.mark.parametrize("name", [n for n, c in CONTROLLERS.items() if c.state])
def test_readme_and_firmware_headers_give_the_descriptors_units(name):
    controller = CONTROLLERS[name]
    state = ", ".join(f"{entry} [{unit}]" for entry, unit in controller.state)
    for precision in ("f32", "f64"):
        header = GENERATED / "firmware" / f"{controller.firmware_name}_{precision}.h"
        assert f"/* controller state: {state} */" in header.read_text()
    page = (GENERATED / f"dcl_{name}.md").read_text()
    assert f"| `xc` | {len(controller.state)}x1 | {state} |" in page
