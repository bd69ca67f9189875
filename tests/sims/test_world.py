"""World and episode set-up: input checks raise the toolkit's errors, μ comes from the design."""

from __future__ import annotations

import numpy as np
import pytest

from sims.design import load_sim_design
from sims.loop import tool_friction
from sims.world import DEFAULT_FRICTION, PegHoleSpec, build_hole, build_plant
from toolkit.errors import SimulationError
from toolkit.spec import default_system_path


def test_hole_wall_thinner_than_two_chamfers_is_a_simulation_error():
    with pytest.raises(SimulationError, match=r"wall thickness \(4 mm\) must be at least twice the chamfer \(3 mm\)"):
        build_hole(np.eye(4), PegHoleSpec(wall=0.004, chamfer=0.003))


def test_plant_with_a_hole_needs_the_desired_pose():
    with pytest.raises(SimulationError, match="wTe_desired"):
        build_plant(np.eye(4), None, with_hole=True)


def test_friction_comes_from_the_design_contact_model(tmp_path):
    """μ of the peg/hole is the tool's force sensor's ``contact.friction``."""
    text = default_system_path().read_text(encoding="utf-8")
    line = "friction = 0.3 "
    assert text.count(line) == 1
    path = tmp_path / "mu.toml"
    path.write_text(text.replace(line, "friction = 0.45 "), encoding="utf-8")
    assert tool_friction(load_sim_design(path)) == 0.45
    assert tool_friction(load_sim_design()) == 0.3 == DEFAULT_FRICTION
    assert PegHoleSpec().mu == DEFAULT_FRICTION and PegHoleSpec(friction=0.1).mu == 0.1


@pytest.mark.parametrize("bad, match", [("right=x", "expected 'sensor=κ"), ("right=0", "sum to > 0")])
def test_malformed_weight_string_is_an_input_error(bad, match):
    from sims.loop import parse_weights
    from toolkit.errors import InputError

    assert parse_weights(load_sim_design(), "left=1,right=3") == {"left": 0.25, "right": 0.75}
    with pytest.raises(InputError, match=match):
        parse_weights(load_sim_design(), bad)
