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
    seed: Annotated[int, typer.Option(help="Random seed (demo scene, filters).")] = 0,
) -> None:
    """Serve the page: the scene with its objects, the dialogue, the partner's actions live."""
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
    uvicorn.run(create_app(world), host=bind, port=port, log_level="warning", ws="websockets")


def register(app: typer.Typer) -> None:
    """Add ``mirrorsim serve`` to the application."""
    app.command("serve")(serve_command)
