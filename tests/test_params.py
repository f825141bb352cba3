import math

import numpy as np
import pytest

from ssap_env.layout import PARAMS
from ssap_env.params import SpacecraftParams


def test_defaults_are_the_papers_section_4():
    p = SpacecraftParams()
    assert p.inertia == (10.0, 9.0, 8.0)
    assert p.wheel_inertia == 1e-3
    assert p.wheel_time_constant == 0.2
    assert p.max_torque == 0.05
    assert p.residual_momentum == 0.85
    assert p.integration_step == 0.05
    row = p.as_row()
    minv = row[PARAMS["inv_coupled_inertia"]]
    assert minv[0] == 1.0 / (10.0 - 1e-3)
    assert minv[2] == 1.0 / 8.0
    assert tuple(row[PARAMS["inertia"]]) == p.inertia
    assert row[PARAMS.at("max_torque")] == p.max_torque
    assert not row.flags.writeable


def test_frozen_and_replace_revalidates():
    p = SpacecraftParams()
    with pytest.raises(AttributeError):
        p.max_torque = 1.0  # type: ignore[misc]
    assert p.replace(max_torque=0.025).max_torque == 0.025
    with pytest.raises(ValueError, match="max_torque"):
        p.replace(max_torque=-1.0)
    with pytest.raises(TypeError, match="unknown SpacecraftParams field"):
        p.replace(mass=3.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"inertia": (10.0, -9.0, 8.0)}, r"inertia\[1\]"),
        ({"inertia": (10.0, 0.0, 8.0)}, r"inertia\[1\]"),
        ({"inertia": (10.0, math.nan, 8.0)}, r"inertia\[1\]"),
        ({"inertia": (10.0, math.inf, 8.0)}, r"inertia\[1\]"),
        ({"inertia": (20.0, 9.0, 8.0)}, "not a rigid body"),
        ({"inertia": (10.0, 9.0)}, "three principal moments"),
        ({"wheel_inertia": 0.0}, "wheel_inertia"),
        ({"wheel_inertia": 1.0}, "wheel_inertia"),
        ({"max_torque": 0.0}, "max_torque"),
        ({"max_torque": -0.05}, "max_torque"),
        ({"max_wheel_momentum": 0.0}, "max_wheel_momentum"),
        ({"wheel_time_constant": 0.0}, "wheel_time_constant"),
        ({"residual_momentum": 0.0}, "residual_momentum"),
        ({"residual_momentum": -1.0}, "residual_momentum"),
        ({"residual_momentum": 3.0}, "below max_wheel_momentum"),
        ({"integration_step": 0.0}, "integration_step"),
        ({"integration_step": 0.5}, "integration_step"),
        ({"max_torque": True}, "max_torque"),
        ({"max_torque": "0.05"}, "max_torque"),
    ],
)
def test_bad_parameters_name_the_field(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        SpacecraftParams(**kwargs)


def test_error_message_gives_the_allowed_range():
    with pytest.raises(ValueError, match=r"\(0, inf\)"):
        SpacecraftParams(max_torque=-1.0)
    with pytest.raises(ValueError, match=r"\(0, 0\.1\]"):
        SpacecraftParams(integration_step=0.2)


def test_wheel_axes_and_inertia_matrix():
    p = SpacecraftParams()
    np.testing.assert_array_equal(p.wheel_axes, [[1, 0], [0, 1], [0, 0]])
    np.testing.assert_array_equal(p.inertia_matrix, np.diag([10.0, 9.0, 8.0]))
