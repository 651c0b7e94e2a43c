"""``mirrorsim ground corpus | perceive | gre3d3`` (and ``ground learn`` from ``cli_lexicon``).

Heavy imports stay inside the commands so that ``mirrorsim --help`` is fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from mirrorsim.io import InputError
from mirrorsim.language.cli_group import ground


@ground.command("corpus")
def corpus_command(
    out: Annotated[
        Path, typer.Option("--out", help="Folder to write corpus.jsonl, truth.json and img/ into.")
    ],
    size: Annotated[
        int, typer.Option("--size", help="Number of utterances (the thesis: 266).")
    ] = 266,
    seed: Annotated[int, typer.Option("--seed", help="Random seed.")] = 0,
    images: Annotated[
        bool,
        typer.Option(
            "--images/--features", help="Render images (default) or write measured features."
        ),
    ] = True,
) -> None:
    """Write a simulated teacher's corpus like the thesis's 4.5.1 (simple and complex utterances)."""
    import numpy as np

    from mirrorsim.language.teacher import TeacherParams, write_lesson

    if size < 1:
        raise InputError(f"expected a positive number of utterances, found {size}", field="--size")
    paths = write_lesson(
        out,
        np.random.default_rng(seed),
        TeacherParams(n_samples=size),
        images=images,
        progress=True,
    )
    typer.echo(f"corpus: {paths['corpus']} ({size} utterances); ground truth: {paths['truth']}")


@ground.command("perceive")
def perceive_command(
    image: Annotated[Path, typer.Argument(help="A PNG or JPEG image of objects on a table.")],
) -> None:
    """Print the objects seen in IMAGE and their features (Table 4.1) as JSON."""
    import json

    from mirrorsim.io import to_jsonable
    from mirrorsim.language.features import CHANNELS, SHAPE_FEATURES, spatial_features
    from mirrorsim.language.perception import perceive
    from mirrorsim.sim.shapes_render import read_png

    if not image.is_file():
        raise InputError("image file not found", path=image)
    img = read_png(image)
    if img is None:
        raise InputError("not a readable PNG/JPEG image", path=image)
    try:
        objs = perceive(img)
    except ValueError as exc:  # e.g. an image under 8 x 8 pixels
        raise InputError(str(exc), path=image) from None
    pairs = [
        {"referent": i, "landmark": j, "v": spatial_features(a, b).tolist()}
        for i, a in enumerate(objs)
        for j, b in enumerate(objs)
        if i != j
    ]
    doc = {
        "image": str(image),
        "width": img.shape[1],
        "height": img.shape[0],
        "channels": dict(CHANNELS),
        "shape_features": list(SHAPE_FEATURES),
        "objects": [o.to_json() for o in objs],
        "spatial": pairs,
    }
    typer.echo(json.dumps(to_jsonable(doc), indent=2))


@ground.command("gre3d3")
def gre3d3_command(
    out: Annotated[Path, typer.Option("--out", help="Folder to write corpus.jsonl and img/ into.")],
    data: Annotated[
        Path | None,
        typer.Option(
            "--data", help="The GRE3D3 folder (default: ../shared/data/gre3d3, found from here)."
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the rendering.")] = 0,
    text: Annotated[
        str, typer.Option("--text", help="'original' (as typed) or 'cleaned'.")
    ] = "original",
) -> None:
    """Render GRE3D3's 20 scenes and write its 630 descriptions as a corpus."""
    import numpy as np

    from mirrorsim.language.gre3d3 import gre3d3_corpus

    if text not in ("original", "cleaned"):
        raise InputError(f"expected 'original' or 'cleaned', found {text!r}", field="--text")
    if data is None:
        from mirrorsim.datasets import DataUnavailable, shared_data

        try:
            data = shared_data("gre3d3", "descriptions.xml")
        except DataUnavailable as exc:
            raise InputError(str(exc), field="--data") from None
    if not data.is_dir():
        raise InputError("GRE3D3 folder not found", path=data)
    g = gre3d3_corpus(data, np.random.default_rng(seed), text=text, out=out)
    typer.echo(
        f"corpus: {out / 'corpus.jsonl'} ({len(g.corpus)} descriptions, {len(g.data.participants)} participants, "
        f"{len(g.data.scenes)} scenes; {len(g.corpus.skipped)} skipped)"
    )


def register(app: typer.Typer) -> None:
    """Add the commands (they live in the shared ``ground`` group) and E2's lexicon commands."""
    import importlib

    try:
        cli_lexicon = importlib.import_module("mirrorsim.language.cli_lexicon")
    except ModuleNotFoundError as exc:
        if exc.name != "mirrorsim.language.cli_lexicon":
            raise
    else:
        cli_lexicon.register(app)
