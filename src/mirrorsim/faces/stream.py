"""Recognition frame by frame: the page's live bars and ``mirrorsim recognize --follow``.

:class:`Follower` feeds one observation at a time to
:class:`mirrorsim.understand.filter.ActionFilter` and applies the decision rule of 3.4.1
(:func:`mirrorsim.understand.decision.decide`) to the model posterior and to its target
marginal as frames arrive, so each frame's report carries the decision once it is made.

:func:`follow` reads observations as they arrive (CSV lines ``t,x,y[,z]`` after a header, or
JSON Lines ``{"t": .., "x": .., "y": ..[, "z": ..]}``), writes one JSON line per frame and
flushes it before reading the next line, so a pipe's reader is at most one frame behind::

    {"frame": 0, "t": 0.0, "posterior": {"cup-A/approach-straight": 0.12, ...},
     "decision": null, "goal": {"cup-A": 0.5, "cup-B": 0.5}, "goal_decision": null}
    {"line": 7, "error": "field 'x': expected a number, found 'abc'"}

A bad line gets an error line naming it and the stream goes on; a bad CSV header (no
``t,x,y`` columns) or a first line that is neither CSV nor JSON is an
:class:`~mirrorsim.io.InputError` (exit 2).
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.io import InputError
from mirrorsim.understand.decision import HOLD, THRESHOLD

__all__ = [
    "Follower",
    "follow",
    "follow_command",
    "model_dim",
    "parse_header",
    "warm_up",
    "ROUND",
]

#: Decimals of the probabilities written per frame.
ROUND = 6


class _Window(NamedTuple):
    t: deque
    post: deque


class Follower:
    """One partner followed frame by frame (its own filter and random stream).

    Parameters
    ----------
    repertoire : Repertoire
    particles : int
    rng : numpy.random.Generator
    threshold, hold : the decision rule of 3.4.1 (0.7, 5 frames)
    """

    def __init__(
        self,
        repertoire: Any,
        *,
        particles: int,
        rng: np.random.Generator,
        threshold: float = THRESHOLD,
        hold: int = HOLD,
    ) -> None:
        from mirrorsim.understand.filter import ActionFilter, FilterConfig

        self.repertoire = repertoire
        self.threshold = threshold
        self.hold = hold
        self._filter = ActionFilter(repertoire, FilterConfig(n_particles=particles), rng=rng)
        self._targets = tuple(dict.fromkeys(t for t in repertoire.target if t is not None))
        self._models = _Window(deque(maxlen=hold), deque(maxlen=hold))
        self._goals = _Window(deque(maxlen=hold), deque(maxlen=hold))
        self.frame = -1
        self.last_t: float | None = None
        self.decision: Any = None
        self.goal_decision: Any = None

    def _decide(self, window: _Window, t: float, post: np.ndarray, labels) -> Any:
        from mirrorsim.understand.decision import decide

        window.t.append(t)
        window.post.append(post)
        # the first frame at which the rule holds has the hold's frames last: a window of
        # ``hold`` frames sees it then, at its last frame
        d = decide(np.array(window.post), np.array(window.t), labels, self.threshold, self.hold)
        return None if d is None else d._replace(frame=self.frame)

    def step(self, t: float, z: Any) -> dict[str, Any]:
        """Assimilate the observation ``z`` (shape (d,)) taken at time ``t`` [s].

        Returns the frame's report (see the module docstring).

        Raises
        ------
        ValueError
            ``t`` not after the last frame's, or ``z`` not of the repertoire's dimension or
            not finite (the filter's state is then as it was).
        """
        from mirrorsim.understand.repertoire import target_marginal

        zz = np.asarray(z, dtype=float)
        if zz.shape != (self.repertoire.dim,) or not np.all(np.isfinite(zz)):
            raise ValueError(
                f"expected {self.repertoire.dim} finite coordinates, found {zz.tolist()}"
            )
        if not math.isfinite(t):
            raise ValueError(f"t must be a finite number, found {t}")
        if self.last_t is not None and t <= self.last_t:
            raise ValueError(f"t must increase: found t={t:g} after t={self.last_t:g}")
        dt = 0.0 if self.last_t is None else t - self.last_t
        step = self._filter.update(zz, dt)
        self.frame += 1
        self.last_t = t
        labels = self.repertoire.labels
        if self.decision is None:
            self.decision = self._decide(self._models, t, step.posterior, labels)
        report: dict[str, Any] = {
            "frame": self.frame,
            "t": t,
            "posterior": {
                lab: round(float(p), ROUND) for lab, p in zip(labels, step.posterior, strict=True)
            },
            "decision": None if self.decision is None else self.decision.to_json(),
        }
        if self._targets:
            ids, marg = target_marginal(step.posterior[None], self.repertoire)
            if self.goal_decision is None:
                self.goal_decision = self._decide(self._goals, t, marg[0], list(ids))
            report["goal"] = {i: round(float(p), ROUND) for i, p in zip(ids, marg[0], strict=True)}
            report["goal_decision"] = (
                None if self.goal_decision is None else self.goal_decision.to_json()
            )
        return report


def warm_up(repertoire: Any, *, frames: int = 60, particles: int = 64) -> float:
    """Load the filter's compiled kernels before the first real frame; returns the seconds.

    The particle filter's numba kernels come from numba's on-disk cache, each loaded at its
    first call: 20-180 ms for the first two frames and for the first resampling, which put
    a stream's first answers several frames behind. A throwaway :class:`Follower` (its own
    filter, random stream ``default_rng(0)`` and ``particles``; nothing of it is kept) runs
    over a reach that :func:`~mirrorsim.understand.repertoire.simulate` draws for the
    repertoire's first model, at 100 frames/s.

    Parameters
    ----------
    repertoire : Repertoire
    frames : int
        Frames of the throwaway reach (>= 2; enough for the filter to resample).
    particles : int

    Raises
    ------
    ValueError
        ``frames`` < 2.
    """
    import time

    if frames < 2:
        raise ValueError(f"warm_up needs at least 2 frames, not {frames}")
    from mirrorsim.understand.repertoire import simulate

    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    t, _, z = simulate(repertoire, 0, frames - 1, rng=rng, dt=0.01)
    throwaway = Follower(repertoire, particles=particles, rng=rng)
    for k in range(t.shape[0]):
        throwaway.step(float(t[k]), z[k])
    return time.perf_counter() - t0


def parse_header(line: str) -> tuple[str, ...] | None:
    """The columns of a CSV header line, or None when the line is JSON (starts with ``{``).

    Raises
    ------
    InputError
        No ``t``, ``x`` and ``y`` columns, or a column other than ``t, x, y, z``.
    """
    text = line.strip().lstrip("\ufeff")
    if text.startswith("{"):
        return None
    cols = tuple(c.strip().lower() for c in text.split(","))
    missing = [c for c in ("t", "x", "y") if c not in cols]
    unknown = [c for c in cols if c not in ("t", "x", "y", "z")]
    if missing or unknown or len(set(cols)) != len(cols):
        raise InputError(
            f"expected a CSV header t,x,y[,z] or JSON Lines, found {text[:80]!r}",
            path="<stdin>",
            line=1,
            field=", ".join(missing or unknown) or "header",
        )
    return cols


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise ValueError(f"field '{name}': expected a number, found {value!r}")
    try:
        v = float(value)
    except ValueError:
        raise ValueError(f"field '{name}': expected a number, found {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"field '{name}': expected a finite number, found {value!r}")
    return v


def _parse(line: str, cols: tuple[str, ...] | None, dim: int) -> tuple[float, list[float]]:
    names = ("x", "y", "z")[:dim]
    if cols is None:
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ValueError(f"not JSON ({exc.msg})") from None
        if not isinstance(obj, dict):
            raise ValueError('expected a JSON object {"t": .., "x": .., "y": ..}')
        missing = [k for k in ("t", *names) if k not in obj]
        if missing:
            raise ValueError(f"field '{missing[0]}': missing")
        return _number(obj["t"], "t"), [_number(obj[k], k) for k in names]
    cells = [c.strip() for c in line.split(",")]
    if len(cells) != len(cols):
        raise ValueError(f"expected {len(cols)} cells ({','.join(cols)}), found {len(cells)}")
    row = dict(zip(cols, cells, strict=True))
    missing = [k for k in names if k not in row]
    if missing:
        raise ValueError(f"field '{missing[0]}': the header has no such column")
    return _number(row["t"], "t"), [_number(row[k], k) for k in names]


def follow(
    follower: Follower,
    lines: Iterable[str],
    emit: Callable[[dict[str, Any]], None],
) -> Follower:
    """Follow a stream of observation lines until it ends (see the module docstring).

    Parameters
    ----------
    follower : Follower
    lines : iterable of str
        Read lazily: each line is answered before the next is read.
    emit : callable
        Called with each frame's report or ``{"line", "error"}``; it should write and flush.

    Raises
    ------
    InputError
        A bad CSV header (line 1).
    """
    cols: tuple[str, ...] | None = ()
    dim = follower.repertoire.dim
    for lineno, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        if cols == ():
            cols = parse_header(raw)
            if cols is not None:
                if dim == 3 and "z" not in cols:
                    raise InputError(
                        "the scene is 3-D: the header needs a z column",
                        path="<stdin>",
                        line=lineno,
                        field="z",
                    )
                continue
        try:
            t, z = _parse(raw.strip(), cols, dim)
            report = follower.step(t, z)
        except ValueError as exc:
            emit({"line": lineno, "error": str(exc)})
            continue
        emit(report)
    return follower


def model_dim(scene: Any, repertoire: Any) -> int:
    """The dimension of the positions ``recognize`` expects: the scene's, else the repertoire's."""
    if scene is not None:
        from mirrorsim.understand.io import read_scene

        return read_scene(scene).dim
    from mirrorsim.understand.learned import load_repertoire

    return load_repertoire(repertoire).dim


def follow_command(
    *,
    scene: Any,
    repertoire: Any,
    particles: int,
    threshold: float,
    hold: int,
    seed: int,
    observations: Any = None,
    batch: Any = None,
    out: Any = None,
    plot: Any = None,
) -> None:
    """``mirrorsim recognize --follow``: stdin to stdout, one JSON line per frame.

    The repertoire is the one ``recognize`` builds (the scene's models, or a learned
    REPERTOIRE.json with the scene's context prior). A reader that closes the pipe early
    (``| head``) ends the command quietly.

    Raises
    ------
    InputError
        Options that do not go with ``--follow``, a bad scene or repertoire, a phase-indexed
        (version 2) repertoire, or a bad CSV header.
    """
    import os
    import sys

    from mirrorsim.understand.cli_recognize import _repertoire
    from mirrorsim.understand.repertoire import Repertoire

    for given, name in ((observations, "--observations"), (batch, "--batch")):
        if given is not None:
            raise InputError(f"--follow reads standard input: give no {name}", field=name)
    for given, name in ((out, "--out"), (plot, "--plot")):
        if given is not None:
            raise InputError(
                f"--follow writes one JSON line per frame to standard output: give no {name}",
                field=name,
            )
    rep = _repertoire(scene, repertoire, model_dim(scene, repertoire), "<stdin>")
    if not isinstance(rep, Repertoire):
        raise InputError(
            "--follow streams the potential-field models (a scene, or REPERTOIRE.json "
            "version 1); a phase-indexed repertoire (version 2) is recognised whole, "
            "with --observations",
            path=repertoire,
            field="--repertoire",
        )
    follower = Follower(
        rep,
        particles=particles,
        rng=np.random.default_rng(seed),
        threshold=threshold,
        hold=hold,
    )
    warm_up(rep)  # the kernels loaded before the first line, not while the tracker waits
    stdout = sys.stdout

    def emit(report: dict[str, Any]) -> None:
        stdout.write(json.dumps(report) + "\n")
        stdout.flush()

    try:
        # readline, not the file's iterator: each line is answered as soon as it arrives
        follow(follower, iter(sys.stdin.readline, ""), emit)
    except BrokenPipeError:
        # the reader went away: nothing more can be written, and that is not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stdout.fileno())
