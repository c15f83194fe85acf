"""Physical checks on a URDF, made before Pinocchio builds the model.

Pinocchio loads a negative or NaN mass, or an inertia that no rigid body can have, silently as a
valid model; the first symptom is then a non-positive-definite mass matrix deep inside a
simulation. These checks read the URDF with yourdfpy (which keeps link names and the inertial
elements exactly as written) and raise :class:`hydrobs.ModelError` naming the link, the value and
what is valid.

Rules (a *moving link* is the child of a joint that is not ``fixed``):

1. every ``<mass>`` must be a finite number >= 0, and > 0 on a moving link;
2. every inertia tensor (about the centre of mass) must be finite, positive definite and satisfy
   the triangle inequality ``I_a + I_b >= I_c`` of its principal moments (relative slack 1e-9 of
   the trace, so that the equality cases of thin rods and plates pass); the one exception is an
   all-zero tensor (a point mass) on a link attached by a fixed joint, which Pinocchio lumps
   into its parent body;
3. a moving link must carry an ``<inertial>``, or a link fixed to it must (Pinocchio then lumps
   the masses into one body); otherwise the joint moves a massless body and M(q) is singular;
4. joint limits, where given, must be finite with lower <= upper;
5. a revolute, continuous or prismatic joint needs a finite non-zero ``<axis>`` (a zero axis
   loads, and fails later as a singular mass matrix);
6. no ``<mimic>`` joint (``mimic="refuse"``, the default): Pinocchio builds a mimic joint (with
   its ``mimic=False``, the way hydrobs loads) as an independent joint, silently dropping the
   coupling, and its forward dynamics (ABA, which the plants use) does not support the coupled
   form; refused with the joint's name. ``mimic="independent"`` accepts it as an independent
   joint, explicitly (the name table does so for "panda", whose second finger joint mimics
   the first: nv = 9).

Errors of the URDF itself (well-formed XML that urdfdom rejects, e.g. a misspelt joint type)
are reported by :func:`build_pinocchio_model` with urdfdom's own message, which the C++ parser
prints on the process's stderr only.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import ModelError

#: relative slack of the triangle inequality, as a fraction of the trace of the inertia
TRIANGLE_RTOL = 1e-9


def load_urdf_description(path: str | Path):
    """Parse ``path`` with yourdfpy (no meshes loaded); :class:`ModelError` if it cannot."""
    import yourdfpy  # local: keeps ``import hydrobs`` light

    path = Path(path)
    if not path.is_file():
        raise ModelError(f"URDF file {str(path)!r} does not exist; give the path of a .urdf file "
                         "or one of the robot names of hydrobs.robot.available_robots()")
    import xml.etree.ElementTree as ET
    try:  # yourdfpy silently "recovers" broken XML; refuse it instead
        ET.parse(str(path))
    except ET.ParseError as exc:
        raise ModelError(f"cannot parse URDF {str(path)!r}: {exc}; fix the XML") from exc
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as exc:  # yourdfpy raises several types for malformed XML
        raise ModelError(f"cannot parse URDF {str(path)!r}: {exc}") from exc
    return urdf.robot


#: what ``mimic=`` accepts (module docstring, rule 6)
MIMIC_MODES = ("refuse", "independent")


def check_urdf(path: str | Path, *, mimic: str = "refuse") -> None:
    """Run every check of this module on the URDF at ``path``; raise :class:`ModelError`."""
    robot = load_urdf_description(path)
    check_robot_description(robot, source=str(path), mimic=mimic)


def _check_inertial(link_name: str, inertial, moving: bool, source: str) -> None:
    mass = inertial.mass
    where = f"link {link_name!r} of {source}"
    if mass is None:
        raise ModelError(f"{where}: <inertial> has no <mass>; give <mass value=...> in kg (> 0)")
    mass = float(mass)
    if not np.isfinite(mass):
        raise ModelError(f"{where}: mass = {mass} is not finite; the mass must be a finite "
                         "number > 0 kg")
    if mass < 0.0:
        raise ModelError(f"{where}: mass = {mass} kg is negative; the mass must be > 0 kg")
    if mass == 0.0 and moving:
        raise ModelError(f"{where}: mass = 0 kg on a link moved by a joint; the mass must be "
                         "> 0 kg (or attach a massless frame with a fixed joint)")
    inertia = inertial.inertia
    if inertia is None:
        if moving:
            raise ModelError(f"{where}: <inertial> has no <inertia>; give ixx..izz in kg m^2 "
                             "about the centre of mass")
        return
    inertia = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        raise ModelError(f"{where}: inertia {inertia.tolist()} has a non-finite entry; every "
                         "entry must be a finite number in kg m^2")
    if not moving and not np.any(inertia):
        return  # a point mass (or massless placeholder) fixed to another link: harmless
    sym = 0.5 * (inertia + inertia.T)
    principal = np.linalg.eigvalsh(sym)
    if principal[0] <= 0.0:
        raise ModelError(f"{where}: inertia (ixx, iyy, izz, ixy, ixz, iyz) = "
                         f"({sym[0, 0]:g}, {sym[1, 1]:g}, {sym[2, 2]:g}, {sym[0, 1]:g}, "
                         f"{sym[0, 2]:g}, {sym[1, 2]:g}) kg m^2 is not positive definite "
                         f"(principal moments {principal.tolist()}); a rigid body needs all "
                         "principal moments > 0")
    tol = TRIANGLE_RTOL * float(np.sum(principal))
    i1, i2, i3 = principal  # ascending, so i1 + i2 >= i3 is the binding inequality
    if i1 + i2 < i3 - tol:
        raise ModelError(f"{where}: principal moments of inertia {principal.tolist()} kg m^2 "
                         f"break the triangle inequality ({i1:g} + {i2:g} < {i3:g}); a rigid "
                         "body needs I_a + I_b >= I_c for every ordering (check the units and "
                         "the axis each entry belongs to)")


def check_robot_description(robot, *, source: str = "the URDF", mimic: str = "refuse") -> None:
    """Check a parsed yourdfpy ``Robot``; see the module docstring for the rules."""
    if mimic not in MIMIC_MODES:
        raise ModelError(f"mimic = {mimic!r} is not one of {MIMIC_MODES}")
    links = {link.name: link for link in robot.links}
    children: dict[str, list] = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint)
    moving_children = {j.child for j in robot.joints if j.type != "fixed"}

    for name, link in links.items():
        if link.inertial is not None:
            _check_inertial(name, link.inertial, name in moving_children, source)

    def fixed_group_has_mass(link_name: str) -> bool:
        link = links.get(link_name)
        if link is not None and link.inertial is not None and link.inertial.mass is not None \
                and float(link.inertial.mass) > 0.0:
            return True
        return any(fixed_group_has_mass(j.child) for j in children.get(link_name, [])
                   if j.type == "fixed")

    for joint in robot.joints:
        if getattr(joint, "mimic", None) is not None and mimic == "refuse":
            m = joint.mimic
            raise ModelError(
                f"joint {joint.name!r} of {source} is a <mimic> joint (follows "
                f"{getattr(m, 'joint', '?')!r} with multiplier {getattr(m, 'multiplier', 1.0)}, "
                f"offset {getattr(m, 'offset', 0.0)}): hydrobs's dynamics (Pinocchio ABA) do not "
                "support mimic joints, and loading would silently make it an independent joint; "
                "remove the <mimic> element or merge the two joints into one, or load it with "
                "load_robot(..., mimic='independent') to make it an independent joint "
                "explicitly (the coupling dropped)")
        if joint.type == "fixed":
            continue
        if joint.type in ("revolute", "continuous", "prismatic"):
            axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0),
                              dtype=float)
            if not (np.all(np.isfinite(axis)) and float(np.linalg.norm(axis)) > 1e-12):
                raise ModelError(
                    f"joint {joint.name!r} of {source} ({joint.type}) has <axis xyz="
                    f"\"{' '.join(f'{v:g}' for v in axis)}\"/>: the axis must be a finite non-zero "
                    "vector (e.g. xyz=\"0 1 0\"); a zero axis makes the mass matrix singular")
        link = links.get(joint.child)
        if link is not None and link.inertial is None and not fixed_group_has_mass(joint.child):
            raise ModelError(f"link {joint.child!r} of {source} is moved by joint {joint.name!r} "
                             f"({joint.type}) but has no <inertial> (and no massive link is "
                             "fixed to it); give it <inertial> with a mass > 0 kg and an inertia "
                             "about its centre of mass, or make the joint fixed")
        lim = joint.limit
        if lim is not None and joint.type in ("revolute", "prismatic"):
            lo, hi = lim.lower, lim.upper
            for label, val in (("lower", lo), ("upper", hi)):
                if val is not None and not np.isfinite(float(val)):
                    raise ModelError(f"joint {joint.name!r} of {source}: {label} limit = {val} "
                                     "is not finite; give finite limits in rad (or m)")
            if lo is not None and hi is not None and float(lo) > float(hi):
                raise ModelError(f"joint {joint.name!r} of {source}: lower limit {lo} > upper "
                                 f"limit {hi}; swap them (lower <= upper)")


def build_pinocchio_model(path: str | Path):
    """``pinocchio.buildModelFromUrdf(path)``; :class:`ModelError` with urdfdom's own message
    when it fails (the C++ parser prints the cause, e.g. ``Joint [j1] has no known type
    [revolut]``, on file descriptor 2 and raises only "does not contain a valid URDF model":
    stderr is captured for the duration of the call and its text put into the error, with the
    line of the file's element urdfdom names; a successful parse's warnings are passed on to
    stderr)."""
    import pinocchio as pin

    path = str(path)
    with tempfile.TemporaryFile(mode="w+b") as cap:
        try:
            saved = os.dup(2)
        except OSError:          # no stderr to capture: build without the cause
            saved = None
        try:
            if saved is not None:
                os.dup2(cap.fileno(), 2)
            try:
                model = pin.buildModelFromUrdf(path)
            finally:
                if saved is not None:
                    os.dup2(saved, 2)
                    os.close(saved)
            cap.seek(0)
            said = cap.read()
            if said:             # warnings of a successful parse: pass them on
                os.write(2, said)
            return model
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError
            cap.seek(0)
            said = cap.read().decode("utf-8", "replace").strip()
            lines = [ln.strip() for ln in said.splitlines() if ln.strip()]
            cause = "; ".join(lines[-5:]) if lines else "(urdfdom printed nothing)"
            raise ModelError(f"Pinocchio cannot build {path!r}: {exc}; urdfdom says: {cause}"
                             f"{_element_line(path, said)}; fix that element of the URDF"
                             ) from exc


def _element_line(path: str, said: str) -> str:
    """", at line N of the file (element name=...)" for the first ``[name]`` urdfdom's message
    names, when an element of the file has that name; else ""."""
    import re

    m = re.search(r"\[([^\[\]]+)\]", said)
    if m is None:
        return ""
    try:
        text = Path(path).read_text(errors="replace")
    except OSError:
        return ""
    key = f'name="{m.group(1)}"'
    pos = text.find(key)
    if pos < 0:
        return ""
    return f" (the element with {key} is at line {text.count(chr(10), 0, pos) + 1} of the file)"
