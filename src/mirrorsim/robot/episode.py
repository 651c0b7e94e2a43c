"""The robot's loop: babble, learn the words, then carry out scripted spoken commands.

:func:`build_robot` learns the robot's body (:func:`mirrorsim.robot.body.learn_body`), the
dynamics of the objects it pushes while babbling (:func:`mirrorsim.robot.objects.learn_objects`)
and its words (:func:`mirrorsim.robot.teacher.learn_table_words`) once; :func:`run_episodes`
then has the partner teach the verbs (:func:`mirrorsim.robot.verbs.learn_verbs`), whose
learned meanings decide what each command's verb makes the robot do. Each episode then lays out a
fresh table (:func:`mirrorsim.sim.table_world.random_objects`), gives one command of a
scripted kind (:data:`KINDS`), and records what the robot saw, asked, said and did, and what
the physics says happened:

* ``clear``: the intended object described by the fewest of its size, colour and shape
  that single it out ("push the red box");
* ``ambiguous``: described by one attribute that other objects share ("touch the
  cylinder"): the robot must ask;
* ``unknown``: a command in words the robot never heard ("push the blicket");
* ``absent``: an object of a colour that is not on the table;
* ``unreachable``: an object placed beyond the arm's reach (89 cm from the shoulder,
  reach 70 cm);
* ``unknown_verb``: a clear description after a verb the robot was never taught
  ("juggle the red box").

The verbs of the commands are drawn from "push", "touch", "take", "give me" and
"bring me" (:data:`COMMAND_PHRASES`).

The first two must end with the verb carried out on the intended object; the others
with the robot not acting and saying why (its words and the JSON record both say it). An
episode never raises for these: the loop goes on.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from itertools import combinations
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mirrorsim.robot.act import carry_out
from mirrorsim.robot.body import BodyModel, learn_body
from mirrorsim.robot.commands import (
    FIXED_MEANINGS,
    look,
    match_truth,
    parse_command,
    understand_command,
)
from mirrorsim.robot.report import (  # re-exported: the loop's report
    act_lines,
    mirror_lines,
    summarise,
    verb_lines,
    write_report,
)
from mirrorsim.robot.teacher import SHAPE_NOUNS
from mirrorsim.sim.table_world import COLOURS, SHAPES, TableObject, TableWorld, random_objects

__all__ = [
    "KINDS",
    "COMMAND_PHRASES",
    "Robot",
    "build_robot",
    "script_command",
    "run_episode",
    "run_episodes",
    "summarise",
    "mirror_lines",
    "verb_lines",
    "verb_meanings",
    "act_lines",
    "write_report",
]

#: The scripted command kinds, cycled over the episodes.
KINDS = (
    "clear",
    "ambiguous",
    "unknown",
    "clear",
    "absent",
    "ambiguous",
    "unreachable",
    "unknown_verb",
)
#: The verb phrases of the scripted commands.
COMMAND_PHRASES = ("push", "touch", "take", "give me", "bring me")
_NONSENSE = ("blicket", "dax", "wug", "zorble", "toma")
_NONSENSE_VERBS = ("juggle", "fold", "paint", "spin", "squash")


class Robot(NamedTuple):
    """What the robot learned before the episodes.

    Attributes
    ----------
    body : BodyModel
    lexicon : Lexicon
    n_utterances : int
        Utterances of the teacher it learned the words from.
    seconds : dict
        CPU seconds of ``babbling`` (with the learning), ``pushes`` and ``words``.
    objects : tuple of ObjectModel
        The dynamics learned from the babbling pushes.
    objects_report : dict
        :func:`mirrorsim.robot.objects.learn_objects`'s report.
    """

    body: BodyModel
    lexicon: Any
    n_utterances: int
    seconds: dict[str, float]
    objects: tuple[Any, ...] = ()
    objects_report: dict[str, Any] | None = None


def build_robot(rng: np.random.Generator, *, quick: bool = False) -> Robot:
    """Babble and learn the body, push objects and learn their dynamics, learn the words."""
    from mirrorsim.robot.objects import learn_objects
    from mirrorsim.robot.teacher import learn_table_words

    world = TableWorld(())
    body = learn_body(world, rng, n_babble=500 if quick else 2000, max_iter=20 if quick else 40)
    models, obj_report = learn_objects(
        body, rng, pushes=4 if quick else 6, heldout=1 if quick else 2
    )
    c0 = time.process_time()
    lexicon, n = learn_table_words(rng, n_scenes=40 if quick else 80)
    seconds = {
        "babbling": body.seconds,
        "pushes": obj_report["seconds"],
        "words": time.process_time() - c0,
    }
    return Robot(body, lexicon, n, seconds, tuple(models), obj_report)


def _attrs(o: TableObject) -> dict[str, str]:
    return {"size": o.size, "colour": o.colour, "shape": o.shape}


def _describe(o: TableObject, keys: Sequence[str]) -> str:
    words = ["the"]
    if "size" in keys:
        words.append(o.size)
    if "colour" in keys:
        words.append(o.colour)
    words.append(SHAPE_NOUNS[o.shape][0] if "shape" in keys else "one")
    return " ".join(words)


def _matching(objs: Sequence[TableObject], o: TableObject, keys: Sequence[str]) -> int:
    a = _attrs(o)
    return sum(all(_attrs(p)[k] == a[k] for k in keys) for p in objs)


_SUBSETS = [("colour",), ("shape",), ("colour", "shape"), ("size", "colour"), ("size", "shape")]
_SUBSETS += [("size", "colour", "shape")]


def script_command(
    rng: np.random.Generator, objs: Sequence[TableObject], kind: str
) -> tuple[str, str | None, str, int]:
    """A command of ``kind`` about ``objs``: ``(text, intended name or None, kind, matching)``.

    ``matching`` is how many objects of the table the description fits in truth (0 for
    unknown words and absent objects).

    The returned kind is the one realised: an ``ambiguous`` request on a table where no
    attribute is shared becomes ``clear``; ``unreachable`` expects the far object to be the
    last of ``objs``.
    """
    verb = str(rng.choice(COMMAND_PHRASES))
    if kind == "unknown_verb":
        o = objs[int(rng.integers(len(objs)))]
        keys = next((k for k in _SUBSETS if _matching(objs, o, k) == 1), _SUBSETS[-1])
        return f"{rng.choice(_NONSENSE_VERBS)} {_describe(o, keys)}", None, kind, 0
    if kind == "unknown":
        return f"{verb} the {rng.choice(_NONSENSE)}", None, kind, 0
    if kind == "absent":
        present = {o.colour for o in objs}
        free = [c for c in COLOURS if c not in present]
        shape = SHAPES[int(rng.integers(len(SHAPES)))]
        return f"{verb} the {rng.choice(free)} {SHAPE_NOUNS[shape][0]}", None, kind, 0
    if kind == "unreachable":
        o = objs[-1]
        keys = next(k for k in _SUBSETS if _matching(objs, o, k) == 1)
        return f"{verb} {_describe(o, keys)}", o.name, kind, 1
    order = rng.permutation(len(objs))
    if kind == "ambiguous":
        for i in order:
            o = objs[i]
            shared = [
                k for k in combinations(("size", "colour", "shape"), 1) if _matching(objs, o, k) > 1
            ]
            if shared:
                keys = shared[int(rng.integers(len(shared)))]
                return f"{verb} {_describe(o, keys)}", o.name, kind, _matching(objs, o, keys)
        kind = "clear"
    o = objs[int(order[0])]
    keys = next((k for k in _SUBSETS if _matching(objs, o, k) == 1), None)
    if keys is None:  # two identical objects: the full description, still ambiguous
        full = _SUBSETS[-1]
        return f"{verb} {_describe(o, full)}", o.name, "ambiguous", _matching(objs, o, full)
    return f"{verb} {_describe(o, keys)}", o.name, kind, 1


def _far_object(rng: np.random.Generator, objs: Sequence[TableObject]) -> TableObject:
    used = {(o.colour, o.shape) for o in objs}
    while True:
        colour = tuple(COLOURS)[int(rng.integers(len(COLOURS)))]
        shape = SHAPES[int(rng.integers(len(SHAPES)))]
        if (colour, shape) not in used:
            break
    x = float(rng.uniform(-0.25, 0.25))
    return TableObject(
        f"obj{len(objs)}", shape, colour, "small", (x, 0.44), float(rng.uniform(0, np.pi))
    )


def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    import cv2

    img = np.ascontiguousarray(frame)
    cv2.rectangle(img, (0, 0), (img.shape[1], 22), (255, 255, 255), thickness=-1)
    cv2.putText(img, text[:60], (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def run_episode(
    robot: Robot,
    rng: np.random.Generator,
    index: int,
    kind: str,
    *,
    n_objects: int = 5,
    frames: list[np.ndarray] | None = None,
    meanings=None,
) -> dict[str, Any]:
    """One scripted episode; returns its JSON record (see :func:`write_report`).

    ``frames``: a list to which the overhead camera's images (with the robot) are appended
    while it acts, captioned with the command and then with what it said. ``meanings``:
    verb -> the internal-model kinds it means, as learned (default
    :data:`~mirrorsim.robot.commands.FIXED_MEANINGS`).
    """
    from mirrorsim.robot.objects import nearest_model, plan_push, seen_features

    objs = list(random_objects(rng, n_objects))
    if kind == "unreachable":
        objs.append(_far_object(rng, objs))
    command, intended, kind, matching = script_command(rng, objs, kind)
    world = TableWorld(objs)
    rec: dict[str, Any] = {
        "episode": index,
        "kind": kind,
        "command": command,
        "objects": [
            {"name": o.name, "shape": o.shape, "colour": o.colour, "size": o.size, "xy": list(o.xy)}
            for o in objs
        ],
        "intended": intended,
        "matching": matching,
    }
    try:
        seen = look(world)
        names = match_truth(world, seen)
        rec["seen"] = len(seen.objects)
        rec["missed"] = [o.name for o in objs if o.name not in names]
        idx = names.index(intended) if intended in names else None
        res = understand_command(robot.lexicon, seen, command, idx, meanings=meanings)
        acted_on = names[res.target] if res.target is not None else None
        rec["dialogue"] = {
            "verb": res.verb,
            "verb_means": list(res.kinds),
            "act": res.act,
            "settled_on": acted_on,
            "questions": res.questions,
            "candidates": res.candidates,
            "question_bound": math.ceil(math.log2(max(len(seen.objects), 1))),
            "matching_bound": math.ceil(math.log2(max(matching, 1))),
            "unknown_words": list(res.unknown_words),
            "replies": [dict(r) for r in res.replies],
        }
        rec["right_object"] = intended is not None and acted_on == intended
        if frames is not None:
            on_step = _recorder(world, frames, f'"{command}"')
            on_step(world)
        else:
            on_step = None
        if res.target is None:
            rec["outcome"] = {"acted": False, "done": False, "said": res.said, "measured": {}}
        else:
            label = _label(command)
            plan = None
            if res.act == "push":
                model = nearest_model(robot.objects, seen_features(seen.objects[res.target]))
                plan = plan_push(model)
            others = np.delete(seen.xy, res.target, axis=0)
            out = (
                carry_out(
                    world,
                    robot.body,
                    res.act,
                    acted_on,
                    seen.xy[res.target],
                    float(seen.radius[res.target]),
                    label,
                    on_step=on_step,
                    push=plan,
                    avoid=others,
                )
                if acted_on is not None and res.act is not None
                else None
            )
            if out is None:  # perceived something that is not an object of the world
                rec["outcome"] = {
                    "acted": False,
                    "done": False,
                    "said": "I lost sight of it.",
                    "measured": {},
                }
            else:
                rec["outcome"] = {
                    "acted": not out.measured.get("unreachable", False),
                    "done": out.done,
                    "said": out.said,
                    "measured": out.measured,
                }
        if frames is not None:
            for _ in range(8):
                frames.append(_caption(world.render(width=320, height=320), rec["outcome"]["said"]))
    finally:
        world.close()
    rec["success"] = _success(rec)
    return rec


def _label(command: str) -> str:
    _, description = parse_command(command)
    return description or "it"


def _recorder(world: TableWorld, frames: list[np.ndarray], caption: str):
    def on_step(w: TableWorld) -> None:
        frames.append(_caption(w.render(width=320, height=320), caption))

    return on_step


def _success(rec: dict[str, Any]) -> bool:
    """Clear and ambiguous: the intended object, the verb done. Others: not acted, said why."""
    out = rec["outcome"]
    if rec["kind"] in ("clear", "ambiguous"):
        return bool(rec["right_object"] and out["done"])
    if rec["kind"] == "unknown":  # refused for the nonsense noun, not for its verb
        heard = set(rec["dialogue"]["unknown_words"]) & set(_NONSENSE)
        return not out["acted"] and bool(heard) and "know" in out["said"]
    if rec["kind"] == "absent":  # the verb understood, and no object settled on
        d = rec["dialogue"]
        return not out["acted"] and d.get("act") is not None and d["settled_on"] is None
    if rec["kind"] == "unknown_verb":
        return not out["acted"] and "verb" in out["said"]
    return bool(out["measured"].get("unreachable")) and "cannot reach" in out["said"]


def run_episodes(
    n: int,
    seed: int,
    *,
    quick: bool = False,
    video: Path | None = None,
    video_episode: int = 0,
    mirror: bool = True,
    verbs: bool = True,
) -> dict[str, Any]:
    """Build the robot and run ``n`` episodes; the report as a JSON-ready dict.

    ``video``: where to write a GIF of episode ``video_episode`` (MuJoCo renderer, imageio).
    ``mirror``: then watch the partner's reaches with the robot's own models beside the
    hand-written and the demonstration-learned repertoires
    (:func:`mirrorsim.robot.mirror.compare_observers`: 2 tables x 3 reaches a partner
    quick, 5 x 6 full); the report's ``mirror``. ``verbs``: the partner shows each of six
    verbs (3 times quick, 10 full) and the robot grounds them in its own internal models
    (:func:`mirrorsim.robot.verbs.learn_verbs`); the report's ``verbs``.
    """
    if n < 1:
        raise ValueError(f"need at least one episode, found {n}")
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    robot = build_robot(rng, quick=quick)
    learned_verbs = None
    if verbs:  # taught before the commands: their meanings decide what the robot does
        from mirrorsim.robot.verbs import learn_verbs

        learned_verbs = learn_verbs(
            robot.body, np.random.default_rng([seed, 4]), per_verb=3 if quick else 10
        )
    meanings = verb_meanings(learned_verbs)
    episodes = []
    c0 = time.process_time()
    video_note = None
    for i in range(n):
        frames: list[np.ndarray] | None = [] if video is not None and i == video_episode else None
        episodes.append(
            run_episode(robot, rng, i, KINDS[i % len(KINDS)], frames=frames, meanings=meanings)
        )
        if frames:
            import imageio.v2 as imageio

            Path(video).parent.mkdir(parents=True, exist_ok=True)
            imageio.mimsave(video, frames, duration=0.08, loop=0)
            video_note = str(video)
    episodes_cpu = time.process_time() - c0
    report = summarise(robot, episodes)
    if mirror:
        from mirrorsim.robot.mirror import compare_observers

        report["mirror"] = compare_observers(
            robot.body,
            np.random.default_rng([seed, 12]),
            n_tables=2 if quick else 5,
            reaches=3 if quick else 6,
        )
    if learned_verbs is not None:
        report["verbs"] = learned_verbs
    report["verb_meanings"] = {
        "source": "learned from the partner's demonstrations" if verbs else "fixed (--no-verbs)",
        "meanings": {v: sorted(k) for v, k in meanings.items()},
    }
    report["seed"] = seed
    report["quick"] = quick
    report["seconds"] = {
        **{k: round(v, 2) for k, v in robot.seconds.items()},
        "episodes_cpu": round(episodes_cpu, 2),
        "wall_total": round(time.perf_counter() - t0, 2),
    }
    report["video"] = video_note
    return report


def verb_meanings(learned: dict[str, Any] | None) -> dict[str, frozenset[str]]:
    """Verb -> the kinds it means: from :func:`~mirrorsim.robot.verbs.learn_verbs`'s result
    (every taught verb's learned kinds, of its word or the unit it is said in, "point at";
    empty when it learned none), or the fixed meanings."""
    if learned is None:
        return dict(FIXED_MEANINGS)
    words = learned.get("words", {})
    return {
        v: frozenset(words.get(x.get("word", v), {}).get("kinds", ()))
        for v, x in learned["verbs"].items()
    }
