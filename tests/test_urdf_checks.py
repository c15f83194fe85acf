"""Bad robot descriptions and bad arguments: the exception type and what its message names.

Pinocchio itself loads a negative or NaN mass as a valid model (checked first, so these checks
are known to be needed); hydrobs rejects it before Pinocchio builds anything.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import hydrobs
from hydrobs import ModelError, NonFiniteError, ShapeError
from hydrobs.robot import robots_dir

LEG_URDF = robots_dir() / "hyq_leg" / "hyq_leg.urdf"
UPPER_INERTIA = ('<inertia ixx="0.022048" ixy="0" ixz="0" iyy="0.02279408" iyz="0" '
                 'izz="0.002984"/>')


def _mutated(tmp_path, old, new, count=1):
    text = LEG_URDF.read_text()
    assert text.count(old) == count, old  # the mutation really hits the file
    path = tmp_path / "leg.urdf"
    path.write_text(text.replace(old, new))
    return path


def test_pinocchio_alone_accepts_a_negative_mass(tmp_path):
    path = _mutated(tmp_path, '<mass value="1.77"/>', '<mass value="-1.77"/>')
    model = pin.buildModelFromUrdf(str(path))  # no error: this is why hydrobs checks
    assert model.inertias[1].mass == pytest.approx(-1.77)


@pytest.mark.parametrize("old, new, fragments", [
    ('<mass value="1.77"/>', '<mass value="-1.77"/>',
     ["'upper_leg'", "-1.77", "must be > 0 kg"]),
    ('<mass value="1.48"/>', '<mass value="nan"/>', ["'lower_leg'", "nan", "not finite"]),
    ('<mass value="1.48"/>', '<mass value="inf"/>', ["'lower_leg'", "inf", "not finite"]),
    ('<mass value="1.77"/>', '<mass value="0"/>', ["'upper_leg'", "mass = 0", "> 0 kg"]),
    (UPPER_INERTIA, UPPER_INERTIA.replace('iyy="0.02279408"', 'iyy="-0.02279408"'),
     ["'upper_leg'", "not positive definite", "-0.0227"]),
    (UPPER_INERTIA, UPPER_INERTIA.replace('ixy="0"', 'ixy="0.5"'),
     ["'upper_leg'", "not positive definite", "ixy"]),
    (UPPER_INERTIA, UPPER_INERTIA.replace('ixx="0.022048"', 'ixx="0.001"').replace(
        'izz="0.002984"', 'izz="0.001"'),
     ["'upper_leg'", "triangle inequality", "I_a + I_b >= I_c"]),
    (UPPER_INERTIA, UPPER_INERTIA.replace('izz="0.002984"', 'izz="nan"'),
     ["'upper_leg'", "non-finite", "inertia"]),
    ('lower="0.3490658503988659" upper="2.443460952792061"',
     'lower="2.443460952792061" upper="0.3490658503988659"',
     ["'kfe'", "lower limit", "lower <= upper"]),
])
def test_bad_inertial_raises_model_error(tmp_path, old, new, fragments):
    path = _mutated(tmp_path, old, new)
    with pytest.raises(ModelError) as info:
        hydrobs.load_robot(path)
    for frag in fragments:
        assert frag in str(info.value), (frag, str(info.value))


def test_missing_inertial_on_moving_link(tmp_path):
    text = LEG_URDF.read_text()
    start = text.index("<inertial>", text.index('<link name="lower_leg">'))
    end = text.index("</inertial>", start) + len("</inertial>")
    path = tmp_path / "leg.urdf"
    path.write_text(text[:start] + text[end:])
    with pytest.raises(ModelError, match=r"'lower_leg' .* moved by joint 'kfe' .* no <inertial>"):
        hydrobs.load_robot(path)


def test_massless_frame_on_fixed_joint_is_fine():
    # the foot is a frame without inertial on a fixed joint: accepted (it is not a moving link)
    assert hydrobs.load_robot(LEG_URDF).model.existFrame("foot")


def test_missing_file_bad_xml_unknown_name(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        hydrobs.load_robot(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="cannot parse URDF"):
        hydrobs.load_robot(bad)
    with pytest.raises(ModelError, match=r"unknown robot 'hyq_legg'.*hyq_leg"):
        hydrobs.load_robot("hyq_legg")
    with pytest.raises(ModelError, match="task frame 'hand' is not a frame"):
        hydrobs.load_robot("ur5", task_frame="hand")
    with pytest.raises(ModelError, match="thesis task frame"):
        hydrobs.load_robot("hyq_leg", task_frame="upper_leg")


# --------------------------------------------------------------------------- arguments
@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg")


Q, V = np.array([0.1, 1.2]), np.array([0.3, -0.2])


@pytest.mark.parametrize("call, err, fragment", [
    (lambda r: r.M([0.1, 1.2, 0.0]), ShapeError, "q must have shape (2,), got shape (3,)"),
    (lambda r: r.M(np.zeros((2, 1))), ShapeError, "q must have shape (2,)"),
    (lambda r: r.M([0.1, math.nan]), NonFiniteError, "q[1] = nan is not finite"),
    (lambda r: r.G([math.inf, 0.0]), NonFiniteError, "q[0] = inf"),
    (lambda r: r.M(np.array([0.1, np.nan])), NonFiniteError, "q[1] = nan"),  # ndarray path
    (lambda r: r.nle(Q, np.array([np.inf, -np.inf])), NonFiniteError, "v[0] = inf"),
    (lambda r: r.C(Q, [1.0]), ShapeError, "v must have shape (2,)"),
    (lambda r: r.nle(Q, [0.0, math.nan]), NonFiniteError, "v[1]"),
    (lambda r: r.rnea(Q, V, [0.0]), ShapeError, "a must have shape (2,)"),
    (lambda r: r.forward_dynamics(Q, V, [1.0, 2.0, 3.0]), ShapeError, "tau must have shape"),
    (lambda r: r.forward_dynamics(Q, V, [1.0, math.inf]), NonFiniteError, "tau[1] = inf"),
    (lambda r: r.forward_dynamics(Q, V, [0.0, 0.0], f_ext=[1.0, 2.0, 3.0]), ShapeError,
     "f_ext must have shape (2,)"),
    (lambda r: r.forward_dynamics(Q, V, [0.0, 0.0], f_ext=[1.0, math.nan]), NonFiniteError,
     "f_ext[1]"),
    (lambda r: r.task_pose([0.0]), ShapeError, "q must have shape (2,)"),
    (lambda r: r.task_jacobian_dot_v(Q, [math.nan, 0.0]), NonFiniteError, "v[0]"),
    (lambda r: r.frame_position(Q, "hand"), ModelError, "frame 'hand' is not a frame"),
    (lambda r: r.frame_jacobian(Q, 99), ModelError, "frame index 99 out of range"),
])
def test_bad_arguments_raise_named_errors(leg, call, err, fragment):
    with pytest.raises(err) as info:
        call(leg)
    assert fragment in str(info.value)
    assert isinstance(info.value, ValueError)


def test_integer_and_list_arguments_are_accepted(leg):
    assert np.array_equal(leg.M(np.array([0, 1])), leg.M([0.0, 1.0]))
    # huge but finite entries are accepted, and no floating-point warning is raised on the way
    with np.errstate(all="raise"):
        assert np.all(np.isfinite(leg.M(np.array([1e308, 1e308]))))
        with pytest.raises(NonFiniteError):
            leg.nle(Q, np.array([np.inf, -np.inf]))
