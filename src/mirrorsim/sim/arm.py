"""The thesis's three-joint planar arm (2.6.2), simulated in MuJoCo.

The arm moves in the horizontal x-y plane (hinges about z, gravity along -z, so gravity
exerts no torque), its joints limited to ``[-pi/2, pi/2], [0, pi], [0, pi]`` as in the
thesis. The model is written as MJCF in code (:func:`build_mjcf`) from a
:class:`~mirrorsim.models.kinematics.PlanarChain`, so the physics engine and the closed
form of Eq. 2.77 describe the same arm; ``tests/sim/test_arm.py`` checks that the
end-effector site lands where Eq. 2.77 says on random configurations.

Two ways to drive it:

* kinematic: :meth:`ArmSim.set_configuration` writes ``qpos`` and calls ``mj_forward``
  (no dynamics; the way the learners sample "the world" for ``(q, x)`` pairs);
* dynamic: :meth:`ArmSim.step` / :meth:`ArmSim.track` integrate the equations of motion
  with position-servo actuators at each joint (``kp``, joint damping), respecting the joint
  limits as MuJoCo constraints.

Lengths are in the chain's unit (centimetres for
:data:`~mirrorsim.models.kinematics.THESIS_ARM`); MuJoCo works in metres, and the
conversion factor is :attr:`ArmSpec.metres_per_unit`.

Offscreen rendering (:meth:`ArmSim.render`) uses ``MUJOCO_GL=egl`` unless the variable is
already set; where no GL context can be made it raises :class:`RenderUnavailable`.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

if "MUJOCO_GL" not in os.environ and sys.platform.startswith("linux"):
    # Must be chosen before mujoco is imported; EGL renders headless on these machines.
    os.environ["MUJOCO_GL"] = "egl"

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

from mirrorsim.models.kinematics import THESIS_ARM, PlanarChain  # noqa: E402

__all__ = ["ArmSpec", "ArmSim", "RenderUnavailable", "build_mjcf", "write_png"]

Array = NDArray[np.float64]


class RenderUnavailable(RuntimeError):
    """No OpenGL context could be created for offscreen rendering."""


@dataclass(frozen=True)
class ArmSpec:
    """Physical description of the simulated arm.

    Parameters
    ----------
    chain : PlanarChain
        Link lengths (in ``chain.unit``) and joint limits.
    metres_per_unit : float
        Conversion from the chain's unit to metres (0.01 for centimetres).
    link_radius : float
        Capsule radius of each link, in metres.
    density : float
        Link density in kg/m^3.
    kp : float
        Position-servo gain of every joint actuator, N m / rad.
    damping : float
        Joint damping, N m s / rad.
    timestep : float
        Integration step in seconds.
    """

    chain: PlanarChain = field(default=THESIS_ARM)
    metres_per_unit: float = 0.01
    link_radius: float = 0.02
    density: float = 1000.0
    kp: float = 20.0
    damping: float = 4.0
    timestep: float = 0.002

    def __post_init__(self) -> None:
        for name in ("metres_per_unit", "link_radius", "density", "kp", "timestep"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"ArmSpec.{name} must be positive, found {value!r}")
        if not (np.isfinite(self.damping) and self.damping >= 0):
            raise ValueError(f"ArmSpec.damping must be non-negative, found {self.damping!r}")


def build_mjcf(spec: ArmSpec) -> str:
    """The MJCF XML of the arm: nested bodies, one hinge and one capsule per link.

    The end-effector site is ``"ee"``, the joints ``"q1".."qn"``, the position actuators
    ``"a1".."an"``; a mocap body ``"target"`` carries a marker for renders; camera ``"top"``
    looks straight down on the workspace.
    """
    chain = spec.chain
    lengths = [v * spec.metres_per_unit for v in chain.lengths]
    reach = sum(lengths)
    r = spec.link_radius
    colours = ["0.2 0.4 0.8 1", "0.2 0.7 0.4 1", "0.9 0.6 0.1 1", "0.6 0.3 0.7 1"]
    body = ""
    close = ""
    indent = "    "
    for i, (length, lo, hi) in enumerate(zip(lengths, chain.lower, chain.upper, strict=True)):
        pos = "0 0 0" if i == 0 else f"{lengths[i - 1]:.12g} 0 0"
        rgba = colours[i % len(colours)]
        body += (
            f'{indent}<body name="link{i + 1}" pos="{pos}">\n'
            f'{indent}  <joint name="q{i + 1}" type="hinge" axis="0 0 1" limited="true" '
            f'range="{lo:.12g} {hi:.12g}" damping="{spec.damping:.12g}"/>\n'
            f'{indent}  <geom type="capsule" fromto="0 0 0 {length:.12g} 0 0" size="{r:.12g}" '
            f'rgba="{rgba}" density="{spec.density:.12g}"/>\n'
        )
        close = f"{indent}</body>\n" + close
        indent += "  "
    body += f'{indent}<site name="ee" pos="{lengths[-1]:.12g} 0 0" size="{1.2 * r:.12g}" rgba="1 1 1 1"/>\n'
    actuators = "\n".join(
        f'    <position name="a{i + 1}" joint="q{i + 1}" kp="{spec.kp:.12g}" ctrllimited="true" '
        f'ctrlrange="{lo:.12g} {hi:.12g}"/>'
        for i, (lo, hi) in enumerate(zip(chain.lower, chain.upper, strict=True))
    )
    cam_height = 1.1 * reach / np.tan(np.deg2rad(22.5))
    return f"""<mujoco model="planar_arm">
  <compiler angle="radian"/>
  <option timestep="{spec.timestep:.12g}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <visual><global offwidth="1280" offheight="960"/></visual>
  <worldbody>
    <light pos="0 0 {2 * cam_height:.6g}" dir="0 0 -1" directional="true"/>
    <camera name="top" pos="0 0 {cam_height:.6g}" xyaxes="1 0 0 0 1 0"/>
    <geom type="plane" size="{1.5 * reach:.6g} {1.5 * reach:.6g} 0.01" pos="0 0 -{2 * r:.6g}" rgba="0.92 0.92 0.92 1"/>
    <body name="target" mocap="true" pos="{reach:.6g} 0 0">
      <geom type="sphere" size="{1.5 * r:.6g}" rgba="0.9 0.1 0.1 0.8"/>
    </body>
{body}{close}  </worldbody>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""


class ArmSim:
    """A MuJoCo simulation of the arm.

    A simulator is stateful by nature (it holds ``mjData``); every query method returns
    new arrays, and the methods that change the state say so (``set_configuration``,
    ``forward_kinematics``, ``step``, ``track``, ``reset``, and ``render`` when given ``q``).

    Parameters
    ----------
    spec : ArmSpec, optional
    """

    def __init__(self, spec: ArmSpec | None = None) -> None:
        self.spec = ArmSpec() if spec is None else spec
        self.chain = self.spec.chain
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.spec))
        self.data = mujoco.MjData(self.model)
        self._site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._scale = 1.0 / self.spec.metres_per_unit
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ state
    def reset(self, q: ArrayLike | None = None) -> None:
        """Zero velocities and set ``qpos`` (default: zero angles, clipped into the limits)."""
        mujoco.mj_resetData(self.model, self.data)
        if q is None:
            q = np.clip(
                np.zeros(self.chain.n_joints), self.chain.lower_array, self.chain.upper_array
            )
        self.set_configuration(q)

    def _check_q(self, q: ArrayLike) -> Array:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.chain.n_joints,):
            raise ValueError(
                f"joint configuration must have shape ({self.chain.n_joints},), found {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise ValueError(f"joint configuration must be finite, found {q}")
        return q

    def set_configuration(self, q: ArrayLike) -> Array:
        """Kinematic mode: put the arm at ``q`` (``qpos`` then ``mj_forward``).

        Returns the end-effector position, shape (2,), in the chain's unit. The limits are
        not enforced here (``mj_forward`` does not integrate); sample inside them.
        """
        q = self._check_q(q)
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        self.data.ctrl[:] = np.clip(q, self.chain.lower_array, self.chain.upper_array)
        mujoco.mj_forward(self.model, self.data)
        return self.end_effector()

    def configuration(self) -> Array:
        """Current joint angles, shape (n,)."""
        return self.data.qpos.copy()

    def end_effector(self) -> Array:
        """Current end-effector site position in the x-y plane, shape (2,), chain unit."""
        return self.data.site_xpos[self._site, :2] * self._scale

    def forward_kinematics(self, q: ArrayLike) -> Array:
        """End-effector positions measured in the engine for a batch of configurations.

        Parameters
        ----------
        q : array_like, shape (N, n) or (n,)

        Returns
        -------
        ndarray, shape (N, 2) or (2,)
        """
        Q = np.asarray(q, dtype=float)
        single = Q.ndim == 1
        Q = np.atleast_2d(Q)
        out = np.empty((Q.shape[0], 2))
        for k, qk in enumerate(Q):
            out[k] = self.set_configuration(qk)
        return out[0] if single else out

    def site_jacobian(self) -> Array:
        """``dx/dq`` of the end-effector site from ``mj_jacSite``, shape (2, n), chain unit."""
        jacp = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, self.data, jacp, None, self._site)
        return jacp[:2] * self._scale

    # ------------------------------------------------------------------ dynamics
    def step(self, q_target: ArrayLike, n_steps: int = 1) -> Array:
        """Dynamic mode: servo towards ``q_target`` for ``n_steps`` physics steps.

        The target is clipped to the joint limits (the actuators' control range); the
        joints themselves are held inside the limits by MuJoCo's limit constraints.

        Returns the end-effector position after the steps, shape (2,).
        """
        self.data.ctrl[:] = np.clip(
            self._check_q(q_target), self.chain.lower_array, self.chain.upper_array
        )
        mujoco.mj_step(self.model, self.data, nstep=int(n_steps))
        # mj_step leaves site_xpos at the start of its last step; bring it up to qpos.
        mujoco.mj_kinematics(self.model, self.data)
        return self.end_effector()

    def track(self, q_targets: ArrayLike, dt: float = 0.02) -> tuple[Array, Array]:
        """Follow a sequence of joint targets, one every ``dt`` seconds, dynamically.

        Parameters
        ----------
        q_targets : array_like, shape (T, n)
        dt : float
            Time each target is held (rounded to whole physics steps).

        Returns
        -------
        q : ndarray, shape (T, n)
            Joint angles reached at the end of each interval.
        x : ndarray, shape (T, 2)
            End-effector positions at the same instants.
        """
        Q = np.atleast_2d(np.asarray(q_targets, dtype=float))
        n_steps = max(1, round(dt / self.spec.timestep))
        qs = np.empty_like(Q)
        xs = np.empty((Q.shape[0], 2))
        for t, qt in enumerate(Q):
            xs[t] = self.step(qt, n_steps)
            qs[t] = self.configuration()
        return qs, xs

    # ------------------------------------------------------------------ rendering
    def render(
        self,
        path: str | os.PathLike[str] | None = None,
        q: ArrayLike | None = None,
        target: ArrayLike | None = None,
        *,
        width: int = 480,
        height: int = 480,
    ) -> NDArray[np.uint8]:
        """Render the arm from the top camera, optionally at ``q`` and with a target marker.

        Parameters
        ----------
        path : path-like, optional
            Where to write a PNG (atomically).
        q : array_like, shape (n,), optional
            Configuration to show (set kinematically first).
        target : array_like, shape (2,), optional
            Where to draw the red target marker, chain unit.

        Returns
        -------
        ndarray, shape (height, width, 3), uint8

        Raises
        ------
        RenderUnavailable
            If no OpenGL context is available.
        """
        qs = None if q is None else np.asarray(q, dtype=float)[None, :]
        ts = None if target is None else np.asarray(target, dtype=float)[None, :]
        image = self.render_frames(qs, ts, width=width, height=height)[0]
        if path is not None:
            write_png(Path(path), image)
        return image

    def render_frames(
        self,
        qs: ArrayLike | None = None,
        targets: ArrayLike | None = None,
        *,
        width: int = 480,
        height: int = 480,
    ) -> NDArray[np.uint8]:
        """Render several configurations with one GL context (faster than repeated renders).

        Parameters
        ----------
        qs : array_like, shape (K, n), optional
            Configurations; ``None`` renders the current state once.
        targets : array_like, shape (K, 2), optional
            Target marker per frame, chain unit.

        Returns
        -------
        ndarray, shape (K, height, width, 3), uint8

        Raises
        ------
        RenderUnavailable
            If no OpenGL context is available.
        """
        Q = None if qs is None else np.atleast_2d(np.asarray(qs, dtype=float))
        k = 1 if Q is None else Q.shape[0]
        Ts = None if targets is None else np.atleast_2d(np.asarray(targets, dtype=float))
        if Ts is not None and Ts.shape != (k, 2):
            raise ValueError(f"targets must have shape ({k}, 2), found {Ts.shape}")
        try:
            renderer = mujoco.Renderer(self.model, height, width)
        except Exception as exc:  # GL context creation fails in many ways
            raise RenderUnavailable(
                f"offscreen rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}"
            ) from exc
        frames = np.empty((k, height, width, 3), dtype=np.uint8)
        try:
            for i in range(k):
                if Q is not None:
                    self.set_configuration(Q[i])
                if Ts is not None:
                    self.data.mocap_pos[0, :2] = Ts[i] * self.spec.metres_per_unit
                    mujoco.mj_forward(self.model, self.data)
                renderer.update_scene(self.data, camera="top")
                frames[i] = renderer.render()
        finally:
            renderer.close()
        return frames


def write_png(path: str | os.PathLike[str], image: NDArray[np.uint8]) -> None:
    """Write an RGB image (H, W, 3) as PNG, atomically."""
    import cv2

    from mirrorsim.io import atomic_write

    ok, buf = cv2.imencode(".png", image[:, :, ::-1])
    if not ok:
        raise RuntimeError(f"could not encode PNG for {path}")
    with atomic_write(path, "wb") as fh:
        fh.write(buf.tobytes())
