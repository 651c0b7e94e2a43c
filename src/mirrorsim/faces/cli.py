"""``mirrorsim serve``: the robot's face in a web page (issue 13).

Heavy imports (FastAPI, uvicorn, the perception) stay inside the command so that
``mirrorsim --help`` is fast.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated

import typer

from mirrorsim.io import InputError

__all__ = ["register", "serve_command", "check_host"]


def check_host(host: str) -> str:
    """``host`` as uvicorn binds it: an IP address or ``localhost`` (InputError otherwise)."""
    if host == "localhost":
        return host
    try:
        return str(ipaddress.ip_address(host))
    except ValueError:
        raise InputError(
            f"expected an IP address to bind (such as 127.0.0.1) or localhost, found {host!r}",
            field="--host",
        ) from None


def serve_command(
    host: Annotated[str, typer.Option(help="The address to bind (this one only).")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="The TCP port.")] = 8000,
    lexicon: Annotated[
        Path | None, typer.Option(help="A lexicon (with --image); default: the demo's.")
    ] = None,
    image: Annotated[
        Path | None, typer.Option(help="A PNG/JPEG of the table (with --lexicon).")
    ] = None,
    scene: Annotated[
        Path | None, typer.Option(help="SCENE.json of the partner's recording (chapter 3).")
    ] = None,
    observations: Annotated[
        Path | None, typer.Option(help="OBS.csv, the recording the page plays (with --scene).")
    ] = None,
    particles: Annotated[int, typer.Option(help="Particles of each session's filter.")] = 300,
    seed: Annotated[int, typer.Option(min=0, help="Random seed (demo scene, filters), >= 0.")] = 0,
    workers: Annotated[
        int, typer.Option(help="Worker processes (each with its own sessions); 1: this one.")
    ] = 1,
) -> None:
    """Serve the page: the scene with its objects, the dialogue, the partner's actions live."""
    if workers < 1:
        raise InputError(f"expected an integer >= 1, found {workers}", field="--workers")
    if not 0 < port < 65536:
        raise InputError(f"expected a port in 1..65535, found {port}", field="--port")
    bind = check_host(host)
    import uvicorn

    from mirrorsim.faces.server import create_app
    from mirrorsim.faces.world import load_world

    world = load_world(
        lexicon=lexicon,
        image=image,
        scene=scene,
        observations=observations,
        particles=particles,
        seed=seed,
    )
    typer.echo(f"serving {world.source} on http://{bind}:{port}/ (Ctrl-C stops)", err=True)
    if workers == 1:
        uvicorn.run(create_app(world), host=bind, port=port, log_level="warning", ws="websockets")
        return
    import json
    import os

    from mirrorsim.faces.server import WORLD_ENV

    # the files were checked above (load_world); each worker loads the same world again
    os.environ[WORLD_ENV] = json.dumps(
        {
            "lexicon": None if lexicon is None else str(lexicon.resolve()),
            "image": None if image is None else str(image.resolve()),
            "scene": None if scene is None else str(scene.resolve()),
            "observations": None if observations is None else str(observations.resolve()),
            "particles": particles,
            "seed": seed,
        }
    )
    uvicorn.run(
        "mirrorsim.faces.server:app_from_env",
        factory=True,
        workers=workers,
        host=bind,
        port=port,
        log_level="warning",
        ws="websockets",
    )


def register(app: typer.Typer) -> None:
    """Add ``mirrorsim serve`` to the application."""
    app.command("serve")(serve_command)
