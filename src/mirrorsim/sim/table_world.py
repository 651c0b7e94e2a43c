"""A MuJoCo table top for the robot of issue 12: objects, the chapter-2 arm, a partner's hand.

The world, built as MJCF in code (:func:`build_world_mjcf`):

* a **table** (top at ``z = 0``), light grey, lit from above by a spot light that casts
  shadows, and a headlight;
* **objects** as free bodies resting on it (:class:`TableObject`): boxes (square or oblong),
  cylinders, spheres and cups (a cylinder with a handle), in six colours and two sizes;
* the **robot's arm**: the thesis's planar three-joint arm (:data:`THESIS_ARM`, 30/25/15 cm,
  joint limits ``[-pi/2, pi/2] x [0, pi] x [0, pi]``) on the near edge of the table, its links
  15 cm above the table top (above every object: the links never touch them), its base turned
  so that ``q = 0`` points across the table (world ``+y``). At the tip hangs a **finger** on a
  vertical slide (joint ``lift``): raised, it passes over every object; lowered, it stops 1 cm
  above the table and touches and pushes objects (only the finger collides with them). The
  finger can **hold**: every object has a weld equality to the finger (``grasp_<name>``),
  inactive; :meth:`TableWorld.grasp` makes the one the finger touches active at the relative
  pose they have at that moment (a weld made on contact), :meth:`TableWorld.release` lets go;
* the **partner's hand**: a mocap body on the far side; :meth:`TableWorld.replay_partner`
  moves it along a path frame by frame and reads back where the simulator put it (the
  partner's shoulder is :attr:`WorldSpec.partner_base`, facing the robot);
* an **overhead camera** ``"overhead"``: perspective (``fovy`` :data:`FOVY`), 1.2 m above the
  table, looking straight down; :meth:`TableWorld.pixel_to_table` and
  :meth:`TableWorld.table_to_pixel` map between its pixels and table coordinates with the
  pinhole model of that camera;
* a **body camera** :data:`BODY_CAMERA` (``"body"``), the robot's view of its own arm: the
  same lens, straight down from 1.7 m over the middle of the arm's reachable workspace
  (``(0, -0.30)``), so that a :data:`BODY_VIEW` (4:3) image holds every place the finger can
  reach (world ``x`` within +-0.70 m, ``y`` from -0.85 to 0.25 m: past the overhead view's
  sides and behind its near edge, beyond the table's near edge). Only babbling looks
  through it; the objects and the partner are seen in the overhead camera. The mappings
  take ``camera=``.

Coordinates: world metres, ``x`` to the robot's right, ``y`` away from the robot, ``z`` up.
The arm's own frame (what its joints and its learned model speak about) is centimetres with
the origin at the shoulder and ``x`` along world ``+y`` (:meth:`TableWorld.world_to_arm`).
The partner's frame (:meth:`TableWorld.world_to_partner`) is metres from the partner's
shoulder, ``x`` to the partner's right and ``y`` away from the partner: the robot's own
table frame turned by 180 degrees about the table's centre.

Rendering for the robot's eyes hides the arm and the partner (geom group
:data:`ROBOT_GROUP`): the robot looks at the table before it reaches out. Like
:mod:`mirrorsim.sim.arm`, rendering uses ``MUJOCO_GL=egl`` unless set and raises
:class:`~mirrorsim.sim.arm.RenderUnavailable` where no GL context can be made.

Why this module is long (issue 11): it is one world, the MuJoCo model of the table top and
the handle the loop holds on it (:class:`TableWorld`); the bodies' description (the MJCF
written by :func:`build_world_mjcf`) and the accessors, the grasp's welds, the sensing and the
camera address the same body, joint, weld and camera names, so a split would leave two files
that must change together. About a quarter of its lines are docstrings.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mirrorsim.models.kinematics import THESIS_ARM, PlanarChain, forward_kinematics
from mirrorsim.sim.arm import RenderUnavailable, mujoco

__all__ = [
    "SHAPES",
    "COLOURS",
    "SIZES",
    "FOVY",
    "CAMERAS",
    "BODY_CAMERA",
    "BODY_VIEW",
    "ROBOT_GROUP",
    "TableObject",
    "WorldSpec",
    "build_world_mjcf",
    "TableWorld",
    "random_objects",
    "reachable",
]

Array = NDArray[np.float64]

#: Object shapes (physical bodies).
SHAPES: tuple[str, ...] = ("box", "block", "cylinder", "sphere", "cup")
#: Colour name -> reflectance (the same six as the language's scenes).
COLOURS: Mapping[str, tuple[float, float, float]] = MappingProxyType(
    {
        "red": (0.80, 0.12, 0.12),
        "green": (0.15, 0.60, 0.22),
        "blue": (0.12, 0.25, 0.78),
        "yellow": (0.92, 0.82, 0.12),
        "orange": (0.95, 0.50, 0.10),
        "purple": (0.50, 0.18, 0.62),
    }
)
#: Size name -> half width of the object seen from above, metres.
SIZES: Mapping[str, float] = MappingProxyType({"small": 0.03, "large": 0.05})
#: Vertical field of view of the overhead camera, degrees.
FOVY = 45.0
#: The camera that sees the arm's whole reachable workspace (babbling watches the hand in it).
BODY_CAMERA = "body"
#: The world's cameras, by name.
CAMERAS: tuple[str, ...] = ("overhead", BODY_CAMERA)
#: Image size for the body camera, pixels (width, height): 4.9 mm a pixel at the raised finger.
BODY_VIEW = (320, 240)
#: Geom group of the robot's arm and the partner's hand (hidden in the robot's view).
ROBOT_GROUP = 3

_LINK_Z = 0.15  # height of the arm's links above the table top, m
_FINGER_R = 0.015  # finger radius, m
_RAISED = 0.12  # slide of the raised finger, m (0 = lowered, 1 cm above the table)


@dataclass(frozen=True)
class TableObject:
    """One object on the table.

    Attributes
    ----------
    name : str
        Unique body name (letters, digits, ``_``).
    shape : str
        One of :data:`SHAPES` ("block" is an oblong box).
    colour : str
        A key of :data:`COLOURS`.
    size : str
        A key of :data:`SIZES`.
    xy : tuple of 2 float
        Position on the table, metres.
    yaw : float
        Rotation about the vertical, radians.
    """

    name: str
    shape: str
    colour: str
    size: str
    xy: tuple[float, float]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"object shape must be one of {SHAPES}, found {self.shape!r}")
        if self.colour not in COLOURS:
            raise ValueError(
                f"object colour must be one of {tuple(COLOURS)}, found {self.colour!r}"
            )
        if self.size not in SIZES:
            raise ValueError(f"object size must be one of {tuple(SIZES)}, found {self.size!r}")
        if not self.name.replace("_", "").isalnum():
            raise ValueError(f"object name must be letters, digits and _, found {self.name!r}")
        if len(self.xy) != 2 or not all(math.isfinite(v) for v in self.xy):
            raise ValueError(f"object position must be 2 finite numbers, found {self.xy!r}")

    @property
    def half(self) -> float:
        """Half width seen from above, metres."""
        return SIZES[self.size]

    @property
    def height(self) -> float:
        """Height of the body, metres."""
        s = self.half
        return {"box": 2 * s, "block": 1.2 * s, "cylinder": 0.08, "sphere": 2 * s, "cup": 0.09}[
            self.shape
        ]

    def phrase(self) -> str:
        """ "the small red box"."""
        return f"the {self.size} {self.colour} {self.shape}"


@dataclass(frozen=True)
class WorldSpec:
    """Physical settings of the table world.

    Attributes
    ----------
    chain : PlanarChain
        The arm (lengths in cm).
    base : tuple of 2 float
        The shoulder's position on the table, metres.
    kp, damping : float
        Joint servo gain (N m / rad) and joint damping (N m s / rad).
    timestep : float
        Physics step, s.
    density : float
        Objects' density, kg / m^3.
    friction : float
        Sliding friction of objects, table and finger.
    partner_base : tuple of 2 float
        The partner's shoulder on the far side, metres (the robot's ``base`` turned by
        180 degrees about the table's centre); the partner faces ``-y``.
    """

    chain: PlanarChain = THESIS_ARM
    base: tuple[float, float] = (0.0, -0.45)
    kp: float = 300.0
    damping: float = 15.0
    timestep: float = 0.002
    density: float = 400.0
    friction: float = 0.5
    partner_base: tuple[float, float] = (0.0, 0.55)


def _rgba(colour: str) -> str:
    r, g, b = COLOURS[colour]
    return f"{r:.3g} {g:.3g} {b:.3g} 1"


def _object_xml(o: TableObject, spec: WorldSpec) -> str:
    s, h = o.half, o.height
    rgba = _rgba(o.colour)
    common = f'rgba="{rgba}" density="{spec.density:g}" friction="{spec.friction:g} 0.005 0.0001"'
    c, sn = math.cos(o.yaw / 2), math.sin(o.yaw / 2)
    if o.shape == "box":
        geoms = f'<geom type="box" size="{s:.4g} {s:.4g} {h / 2:.4g}" {common}/>'
    elif o.shape == "block":
        geoms = f'<geom type="box" size="{s:.4g} {0.55 * s:.4g} {h / 2:.4g}" {common}/>'
    elif o.shape == "cylinder":
        geoms = f'<geom type="cylinder" size="{s:.4g} {h / 2:.4g}" {common}/>'
    elif o.shape == "sphere":
        geoms = f'<geom type="sphere" size="{s:.4g}" condim="6" {common}/>'
    else:  # cup: a body and a handle
        geoms = (
            f'<geom type="cylinder" size="{s:.4g} {h / 2:.4g}" {common}/>\n'
            f'        <geom type="box" pos="{s + 0.012:.4g} 0 0" size="0.014 0.006 {0.3 * h:.4g}" {common}/>'
        )
    return (
        f'    <body name="{o.name}" pos="{o.xy[0]:.5g} {o.xy[1]:.5g} {h / 2 + 1e-4:.5g}" '
        f'quat="{c:.6g} 0 0 {sn:.6g}">\n'
        f'      <freejoint name="{o.name}_free"/>\n'
        f"        {geoms}\n"
        f"    </body>\n"
    )


def build_world_mjcf(objects: Sequence[TableObject], spec: WorldSpec | None = None) -> str:
    """The MJCF XML of the table world with ``objects`` on it.

    Names: joints ``q1..q3`` and ``lift``, actuators ``a1..a3`` and ``alift``, the finger's
    tip site ``"hand"``, the partner's mocap body ``"partner"``, cameras ``"overhead"`` and
    ``"body"`` (:data:`BODY_CAMERA`),
    object bodies by their :attr:`TableObject.name`, and one inactive weld equality
    ``"grasp_<name>"`` from the finger to each object (the grasp, :meth:`TableWorld.grasp`).
    """
    spec = WorldSpec() if spec is None else spec
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise ValueError(f"object names must be unique, found {names}")
    chain = spec.chain
    L = [v / 100.0 for v in chain.lengths]
    g = ROBOT_GROUP
    links, close, ind = "", "", "      "
    colours = ["0.25 0.25 0.3 1", "0.35 0.35 0.4 1", "0.45 0.45 0.5 1"]
    for i, (length, lo, hi) in enumerate(zip(L, chain.lower, chain.upper, strict=True)):
        pos = "0 0 0" if i == 0 else f"{L[i - 1]:.6g} 0 0"
        links += (
            f'{ind}<body name="link{i + 1}" pos="{pos}" gravcomp="1">\n'
            f'{ind}  <joint name="q{i + 1}" type="hinge" axis="0 0 1" range="{lo:.9g} {hi:.9g}" '
            f'damping="{spec.damping:g}" armature="0.01"/>\n'
            f'{ind}  <geom type="capsule" fromto="0 0 0 {length:.6g} 0 0" size="0.018" '
            f'rgba="{colours[i % 3]}" group="{g}" contype="0" conaffinity="0" density="500"/>\n'
        )
        close = f"{ind}</body>\n" + close
        ind += "  "
    finger = (
        f'{ind}<body name="finger" pos="{L[-1]:.6g} 0 0" gravcomp="1">\n'
        f'{ind}  <joint name="lift" type="slide" axis="0 0 1" range="0 {_RAISED:g}" damping="20"/>\n'
        f'{ind}  <geom type="capsule" fromto="0 0 -0.125 0 0 -0.01" size="{_FINGER_R:g}" '
        f'rgba="0.95 0.95 0.95 1" group="{g}" density="500" friction="{spec.friction:g} 0.005 0.0001"/>\n'
        f'{ind}  <site name="hand" pos="0 0 -0.125" size="0.005" group="{g}"/>\n'
        f"{ind}</body>\n"
    )
    actuators = "\n".join(
        f'    <position name="a{i + 1}" joint="q{i + 1}" kp="{spec.kp:g}" ctrlrange="{lo:.9g} {hi:.9g}"/>'
        for i, (lo, hi) in enumerate(zip(chain.lower, chain.upper, strict=True))
    )
    bx, by = spec.base
    cam_h = 1.2
    objs = "".join(_object_xml(o, spec) for o in objects)
    welds = "".join(
        f'    <weld name="grasp_{o.name}" body1="finger" body2="{o.name}" active="false" '
        f'solref="0.01 1"/>\n'
        for o in objects
    )
    equality = f"  <equality>\n{welds}  </equality>\n" if objects else ""
    return f"""<mujoco model="table_world">
  <compiler angle="radian"/>
  <option timestep="{spec.timestep:g}" gravity="0 0 -9.81" integrator="implicitfast" cone="elliptic"/>
  <visual>
    <global offwidth="960" offheight="960"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>
  <default><geom contype="1" conaffinity="1"/></default>
  <worldbody>
    <light name="spot" pos="0.3 -0.2 2.0" dir="-0.15 0.1 -1" castshadow="true" diffuse="0.55 0.55 0.55" specular="0.05 0.05 0.05" cutoff="60"/>
    <camera name="overhead" pos="0 0.05 {cam_h:g}" xyaxes="1 0 0 0 1 0" fovy="{FOVY:g}"/>
    <camera name="{BODY_CAMERA}" pos="0 -0.3 1.7" xyaxes="1 0 0 0 1 0" fovy="{FOVY:g}"/>
    <geom name="table" type="box" pos="0 0.05 -0.02" size="0.8 0.7 0.02" rgba="0.82 0.82 0.8 1" friction="{spec.friction:g} 0.005 0.0001"/>
    <body name="base" pos="{bx:g} {by:g} {_LINK_Z:g}" quat="0.70710678 0 0 0.70710678">
      <geom type="cylinder" size="0.04 {_LINK_Z / 2:g}" pos="0 0 -{_LINK_Z / 2:g}" rgba="0.2 0.2 0.25 1" group="{g}" contype="0" conaffinity="0"/>
{links}{finger}{close}    </body>
    <body name="partner" mocap="true" pos="0 0.5 0.08">
      <geom type="ellipsoid" size="0.045 0.06 0.02" rgba="0.93 0.75 0.62 1" group="{g}" contype="0" conaffinity="0"/>
      <geom type="capsule" fromto="0 0.06 0 0 0.3 0.05" size="0.03" rgba="0.93 0.75 0.62 1" group="{g}" contype="0" conaffinity="0"/>
    </body>
{objs}  </worldbody>
{equality}  <actuator>
{actuators}
    <position name="alift" joint="lift" kp="400" ctrlrange="0 {_RAISED:g}"/>
  </actuator>
</mujoco>
"""


def reachable(
    chain: PlanarChain, points_cm: ArrayLike, tol: float = 1.0, n: int = 40
) -> NDArray[np.bool_]:
    """Whether the true arm can put its hand within ``tol`` cm of each point (arm frame, cm).

    A grid of ``n^3`` joint configurations over the limits, its closed-form hand positions
    (Eq. 2.77), nearest neighbour per point: the world's designer uses it to lay out scenes
    (the robot itself only knows its learned model).
    """
    d, _ = _reach_tree(chain, n).query(np.atleast_2d(np.asarray(points_cm, dtype=float)))
    return np.asarray(d <= tol)


@functools.lru_cache(maxsize=4)
def _reach_tree(chain: PlanarChain, n: int):
    from scipy.spatial import cKDTree

    grids = [np.linspace(lo, hi, n) for lo, hi in zip(chain.lower, chain.upper, strict=True)]
    Q = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, chain.n_joints)
    return cKDTree(forward_kinematics(chain, Q))


class TableWorld:
    """The simulated table world: physics state, the arm's servo, the camera.

    Stateful like :class:`~mirrorsim.sim.arm.ArmSim` (it holds ``mjData``); query methods
    return new arrays.

    Parameters
    ----------
    objects : sequence of TableObject
    spec : WorldSpec, optional
    """

    def __init__(self, objects: Sequence[TableObject], spec: WorldSpec | None = None) -> None:
        self.spec = WorldSpec() if spec is None else spec
        self.objects = tuple(objects)
        self.chain = self.spec.chain
        self.xml = build_world_mjcf(self.objects, self.spec)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "hand")
        self._finger_geom = int(
            m.body_geomadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "finger")]
        )
        self._qadr = [
            int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"q{i + 1}")])
            for i in range(3)
        ]
        self._lift = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "lift")])
        self._bodies = {
            o.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, o.name) for o in self.objects
        }
        self._cams = {c: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, c) for c in CAMERAS}
        self._partner = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "partner")
        self._finger_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "finger")
        self._welds = {
            o.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"grasp_{o.name}")
            for o in self.objects
        }
        self._dof = {
            o.name: int(
                m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{o.name}_free")]
            )
            for o in self.objects
        }
        self._geom_body = {
            g: o.name
            for o in self.objects
            for g in range(
                int(m.body_geomadr[self._bodies[o.name]]),
                int(m.body_geomadr[self._bodies[o.name]] + m.body_geomnum[self._bodies[o.name]]),
            )
        }
        self._renderers: dict[tuple[int, int], object] = {}
        self.reset()

    # ------------------------------------------------------------------ frames
    def world_to_arm(self, xy: ArrayLike) -> Array:
        """World table coordinates (m) -> the arm's frame (cm), shape (..., 2)."""
        p = np.asarray(xy, dtype=float) - np.asarray(self.spec.base)
        # the base is turned by +90 degrees: arm x = world y, arm y = -world x
        return np.stack([p[..., 1], -p[..., 0]], axis=-1) * 100.0

    def arm_to_world(self, x_cm: ArrayLike) -> Array:
        """The arm's frame (cm) -> world table coordinates (m), shape (..., 2)."""
        a = np.asarray(x_cm, dtype=float) / 100.0
        return np.stack([-a[..., 1], a[..., 0]], axis=-1) + np.asarray(self.spec.base)

    def world_to_partner(self, xy: ArrayLike) -> Array:
        """World table coordinates (m) -> the partner's frame (m), shape (..., 2).

        Origin at the partner's shoulder (:attr:`WorldSpec.partner_base`), ``x`` to the
        partner's right (world ``-x``), ``y`` away from the partner (world ``-y``).
        """
        p = np.asarray(xy, dtype=float) - np.asarray(self.spec.partner_base)
        out: Array = -p
        return out

    def partner_to_world(self, p: ArrayLike) -> Array:
        """The partner's frame (m) -> world table coordinates (m), shape (..., 2)."""
        out: Array = np.asarray(self.spec.partner_base) - np.asarray(p, dtype=float)
        return out

    # ------------------------------------------------------------------ state
    def reset(self, q: ArrayLike = (0.0, 1.2, 1.2)) -> None:
        """Objects at their places, the arm at ``q`` with the finger raised, at rest."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.eq_active[:] = 0  # nothing held
        qq = np.asarray(q, dtype=float)
        self.data.qpos[self._qadr] = qq
        self.data.qpos[self._lift] = _RAISED
        self.data.ctrl[:3] = qq
        self.data.ctrl[3] = _RAISED
        mujoco.mj_forward(self.model, self.data)

    def joints(self) -> Array:
        """The arm's joint angles (what it feels), shape (3,)."""
        return self.data.qpos[self._qadr].copy()

    def hand(self) -> Array:
        """The finger tip's table position, world metres, shape (2,)."""
        return self.data.site_xpos[self._hand, :2].copy()

    def hand_arm(self) -> Array:
        """The finger tip in the arm's frame, cm, shape (2,) (the babbling's "seen hand")."""
        return self.world_to_arm(self.hand())

    def object_xy(self, name: str) -> Array:
        """An object's position on the table, world metres, shape (2,)."""
        return self.data.xpos[self._bodies[name], :2].copy()

    def object_positions(self) -> dict[str, Array]:
        return {o.name: self.object_xy(o.name) for o in self.objects}

    def pose_kinematic(self, q: ArrayLike) -> Array:
        """Put the arm at ``q`` without dynamics; returns the hand in the arm frame (cm)."""
        self.data.qpos[self._qadr] = np.asarray(q, dtype=float)
        self.data.qvel[:] = 0.0
        mujoco.mj_kinematics(self.model, self.data)
        return self.hand_arm()

    def step(self, q_target: ArrayLike, lift: float, seconds: float) -> None:
        """Servo towards ``q_target`` (clipped to the limits) and the finger slide ``lift``.

        ``lift`` is 1 for raised, 0 for lowered (fractions in between).
        """
        lo, hi = self.chain.lower_array, self.chain.upper_array
        self.data.ctrl[:3] = np.clip(np.asarray(q_target, dtype=float), lo, hi)
        self.data.ctrl[3] = float(np.clip(lift, 0.0, 1.0)) * _RAISED
        n = max(1, round(seconds / self.spec.timestep))
        mujoco.mj_step(self.model, self.data, nstep=n)
        mujoco.mj_kinematics(self.model, self.data)

    def finger_distance(self, name: str, cap: float = 0.5) -> float:
        """Distance between the finger's surface and the object's nearest geom, m (<0: overlap)."""
        b = self._bodies[name]
        start, num = int(self.model.body_geomadr[b]), int(self.model.body_geomnum[b])
        best = cap
        for gid in range(start, start + num):
            best = min(
                best,
                mujoco.mj_geomDistance(self.model, self.data, self._finger_geom, gid, cap, None),
            )
        return float(best)

    def finger_contact(self) -> bool:
        """Whether the finger touches anything (the robot's touch sense)."""
        c = self.data.contact[: self.data.ncon]
        g = self._finger_geom
        return bool(np.any((c.geom1 == g) | (c.geom2 == g))) if self.data.ncon else False

    def touching(self) -> tuple[str, ...]:
        """The objects the finger is in contact with now (names, in contact order)."""
        out: list[str] = []
        g = self._finger_geom
        for c in self.data.contact[: self.data.ncon]:
            other = int(c.geom2) if int(c.geom1) == g else int(c.geom1) if int(c.geom2) == g else -1
            name = self._geom_body.get(other)
            if name is not None and name not in out:
                out.append(name)
        return tuple(out)

    def held(self) -> str | None:
        """The object the finger holds (its weld is active), or None."""
        for name, e in self._welds.items():
            if self.data.eq_active[e]:
                return name
        return None

    def grasp(self, name: str | None = None) -> str | None:
        """Close the hand: weld the object the finger touches to it, where it is now.

        The weld's relative pose is the object's pose in the finger's frame at this moment
        (a weld made on contact: nothing jumps). With ``name`` only that object is taken, and
        only if the finger touches it. Returns the name of the object held, or None when the
        finger touches nothing (nothing is held then). Raises ``RuntimeError`` if the hand
        already holds something and ``KeyError`` for a name that is not on the table.
        """
        if name is not None and name not in self._welds:
            raise KeyError(f"no object named {name!r} on the table (have {list(self._welds)})")
        if self.held() is not None:
            raise RuntimeError(f"the hand already holds {self.held()!r}; release it first")
        touched = self.touching()
        pick = name if name in touched else (touched[0] if touched and name is None else None)
        if pick is None:
            return None
        d, f, b = self.data, self._finger_body, self._bodies[pick]
        r1 = d.xmat[f].reshape(3, 3)
        q1_inv, rel_q = np.zeros(4), np.zeros(4)
        mujoco.mju_negQuat(q1_inv, d.xquat[f])
        mujoco.mju_mulQuat(rel_q, q1_inv, d.xquat[b])
        e = self._welds[pick]
        self.model.eq_data[e, 3:6] = r1.T @ (d.xpos[b] - d.xpos[f])
        self.model.eq_data[e, 6:10] = rel_q
        d.eq_active[e] = 1
        return pick

    def release(self) -> str | None:
        """Open the hand; returns the name of the object it held (None if none)."""
        name = self.held()
        if name is not None:
            self.data.eq_active[self._welds[name]] = 0
        return name

    def object_height(self, name: str) -> float:
        """Height of an object's centre above the table top, m."""
        return float(self.data.xpos[self._bodies[name], 2])

    def object_mass(self, name: str) -> float:
        """An object's mass in the simulator, kg (for reports: the robot does not read it)."""
        return float(self.model.body_mass[self._bodies[name]])

    def object_velocity(self, name: str) -> Array:
        """An object's velocity on the table, world m/s, shape (2,) (its free joint's)."""
        a = self._dof[name]
        return self.data.qvel[a : a + 2].copy()

    def finger_force(self, name: str) -> Array:
        """The force the finger exerts on object ``name`` now, world N, shape (2,).

        Summed over their contacts (``mj_contactForce``, normal and friction), the
        horizontal part; zero when they do not touch.
        """
        g, out, f6 = self._finger_geom, np.zeros(3), np.zeros(6)
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g not in (g1, g2) or self._geom_body.get(g2 if g1 == g else g1) != name:
                continue
            mujoco.mj_contactForce(self.model, self.data, i, f6)
            f_world = c.frame.reshape(3, 3).T @ f6[:3]  # on geom2, from geom1
            out += f_world if g1 == g else -f_world
        return out[:2]

    def step_sensing(self, q_target: ArrayLike, lift: float, seconds: float, name: str) -> Array:
        """:meth:`step`, and the mean force of the finger on ``name`` over the interval (N, (2,)).

        What the robot feels in its hand while it pushes (the contact impulse over the
        interval divided by its length), physics step by physics step.
        """
        lo, hi = self.chain.lower_array, self.chain.upper_array
        self.data.ctrl[:3] = np.clip(np.asarray(q_target, dtype=float), lo, hi)
        self.data.ctrl[3] = float(np.clip(lift, 0.0, 1.0)) * _RAISED
        n = max(1, round(seconds / self.spec.timestep))
        total = np.zeros(2)
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)
            total += self.finger_force(name)
        mujoco.mj_kinematics(self.model, self.data)
        return total / n

    def set_partner(self, xy: ArrayLike, z: float = 0.08) -> None:
        """Move the partner's (mocap) hand to ``xy`` (world m)."""
        self.data.mocap_pos[0, :2] = np.asarray(xy, dtype=float)
        self.data.mocap_pos[0, 2] = z
        mujoco.mj_forward(self.model, self.data)

    def partner_hand(self) -> Array:
        """Where the simulator has the partner's hand, world metres, shape (2,)."""
        return self.data.xpos[self._partner, :2].copy()

    def replay_partner(self, path: ArrayLike, z: float = 0.08, on_frame=None) -> Array:
        """Move the partner's hand along ``path`` frame by frame; where the simulator had it.

        Parameters
        ----------
        path : array_like, shape (T, 2)
            World positions, metres, one per frame.
        z : float
            Height of the hand above the table, m.
        on_frame : callable, optional
            Called with the world after each frame (to record a video).

        Returns
        -------
        ndarray, shape (T, 2)
            The hand body's position read from the simulator after each frame.
        """
        xy = np.asarray(path, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or not np.isfinite(xy).all():
            raise ValueError(f"partner path must be finite with shape (T, 2), found {xy.shape}")
        out = np.empty_like(xy)
        for k, p in enumerate(xy):
            self.set_partner(p, z)
            out[k] = self.partner_hand()
            if on_frame is not None:
                on_frame(self)
        return out

    # ------------------------------------------------------------------ camera
    def _renderer(self, width: int, height: int):
        key = (width, height)
        if key not in self._renderers:
            try:
                self._renderers[key] = mujoco.Renderer(self.model, height, width)
            except Exception as exc:  # GL context creation fails in many ways
                import os

                raise RenderUnavailable(
                    f"offscreen rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}"
                ) from exc
        return self._renderers[key]

    def render(
        self,
        *,
        width: int = 480,
        height: int = 480,
        robot: bool = True,
        camera: str = "overhead",
    ) -> NDArray[np.uint8]:
        """A camera's RGB image, shape (height, width, 3).

        ``robot=False`` hides the arm and the partner's hand (the robot's view of the table);
        ``camera`` is one of :data:`CAMERAS`.
        """
        self._cam_id(camera)
        r = self._renderer(width, height)
        opt = mujoco.MjvOption()
        opt.geomgroup[ROBOT_GROUP] = 1 if robot else 0
        opt.sitegroup[ROBOT_GROUP] = 0
        r.update_scene(self.data, camera=camera, scene_option=opt)
        return r.render().copy()

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def _cam_id(self, camera: str) -> int:
        if camera not in self._cams:
            raise ValueError(f"camera must be one of {CAMERAS}, found {camera!r}")
        return int(self._cams[camera])

    def _camera(self, width: int, height: int, camera: str) -> tuple[Array, Array, float]:
        c = self._cam_id(camera)
        pos = self.data.cam_xpos[c].copy()
        rot = self.data.cam_xmat[c].reshape(3, 3).copy()
        f = 0.5 * height / math.tan(math.radians(self.model.cam_fovy[c]) / 2)
        return pos, rot, f

    def pixel_to_table(
        self, uv: ArrayLike, width: int, height: int, z: float = 0.0, camera: str = "overhead"
    ) -> Array:
        """Pixels ``(u right, v down)`` -> the point of the plane at height ``z`` seen there (m).

        Pinhole model of ``camera`` (one of :data:`CAMERAS`; MuJoCo: the camera looks along
        its ``-z``, ``x`` right, ``y`` up; focal length ``(H / 2) / tan(fovy / 2)`` pixels,
        square pixels).

        Returns
        -------
        ndarray, shape (..., 2)
        """
        pos, rot, f = self._camera(width, height, camera)
        uv = np.asarray(uv, dtype=float)
        d_cam = np.stack(
            [(uv[..., 0] - width / 2) / f, -(uv[..., 1] - height / 2) / f, -np.ones(uv.shape[:-1])],
            axis=-1,
        )
        d = d_cam @ rot.T
        t = (z - pos[2]) / d[..., 2]
        return pos[:2] + t[..., None] * d[..., :2]

    def table_to_pixel(
        self, xyz: ArrayLike, width: int, height: int, camera: str = "overhead"
    ) -> Array:
        """World points (m, shape (..., 3), or (..., 2) on the table top) -> pixels (u, v).

        Through ``camera`` (one of :data:`CAMERAS`); returns shape (..., 2).
        """
        pos, rot, f = self._camera(width, height, camera)
        p = np.asarray(xyz, dtype=float)
        if p.shape[-1] == 2:
            p = np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], axis=-1)
        c = (p - pos) @ rot  # camera coordinates
        u = width / 2 + f * c[..., 0] / -c[..., 2]
        v = height / 2 - f * c[..., 1] / -c[..., 2]
        return np.stack([u, v], axis=-1)


def random_objects(
    rng: np.random.Generator,
    n: int,
    spec: WorldSpec | None = None,
    *,
    min_gap: float = 0.04,
    region: tuple[float, float, float, float] = (-0.38, 0.38, -0.28, 0.32),
    push_reach: float = 0.12,
) -> tuple[TableObject, ...]:
    """``n`` objects of random shape, colour and size, placed apart where the arm can push them.

    Each object is put where the true arm reaches both the point ``push_reach`` m behind it
    and the one ``push_reach`` beyond it, radially from the shoulder (:func:`reachable`), and
    at least ``min_gap`` m from every other object's edge. Raises ``RuntimeError`` if the
    region cannot hold them.
    """
    spec = WorldSpec() if spec is None else spec
    base = np.asarray(spec.base)
    out: list[TableObject] = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > 5000:
            raise RuntimeError(f"could not place {n} objects on the table (placed {len(out)})")
        shape = SHAPES[int(rng.integers(len(SHAPES)))]
        colour = tuple(COLOURS)[int(rng.integers(len(COLOURS)))]
        size = tuple(SIZES)[int(rng.integers(len(SIZES)))]
        xy = np.array([rng.uniform(region[0], region[1]), rng.uniform(region[2], region[3])])
        s = SIZES[size] * (1.5 if shape == "cup" else 1.0)
        if any(np.linalg.norm(xy - np.asarray(o.xy)) < s + o.half * 1.5 + min_gap for o in out):
            continue
        radial = (xy - base) / np.linalg.norm(xy - base)
        pts = np.stack([xy - (s + push_reach / 2) * radial, xy + push_reach * radial])
        p = pts - base
        arm = np.stack([p[:, 1], -p[:, 0]], axis=-1) * 100.0
        if not reachable(spec.chain, arm, tol=0.5).all():
            continue
        out.append(
            TableObject(
                f"obj{len(out)}",
                shape,
                colour,
                size,
                (float(xy[0]), float(xy[1])),
                float(rng.uniform(0, np.pi)),
            )
        )
    return tuple(out)
