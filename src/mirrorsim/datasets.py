"""Where the real data sets live (MUSK1, GRE3D3), found the same way by every caller.

The project keeps them beside the repository in ``../shared/data`` (see its README).
:func:`shared_data` looks, in order, in ``$MIRRORSIM_SHARED_DATA``, in ``shared/data`` beside
the current folder or any folder above it, and beside the package's source tree (an
editable install). Experiments that need a data set raise :class:`DataUnavailable` when it is
absent; the demo reports them as skipped, with the reason.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DataUnavailable", "shared_data", "shared_data_root"]


class DataUnavailable(FileNotFoundError):
    """A real data set that an experiment or benchmark needs is not on this machine."""


def _candidates() -> list[Path]:
    out: list[Path] = []
    env = os.environ.get("MIRRORSIM_SHARED_DATA")
    if env:
        out.append(Path(env))
    here = Path.cwd().resolve()
    for folder in (here, *here.parents):
        out.append(folder / "shared" / "data")
        out.append(folder.parent / "shared" / "data")
    src = Path(__file__).resolve()
    for folder in src.parents:
        out.append(folder / "shared" / "data")
    return out


def shared_data_root() -> Path | None:
    """The folder holding the data sets, or None when there is none."""
    for cand in _candidates():
        if cand.is_dir():
            return cand
    return None


def shared_data(name: str, marker: str | None = None) -> Path:
    """The folder of data set ``name`` (``"gre3d3"``, ``"musk1"``).

    Parameters
    ----------
    name : the data set's folder name
    marker : a file that must exist in it (default: any content)

    Raises
    ------
    DataUnavailable
        With the places searched, when the data set is not found.
    """
    for cand in _candidates():
        folder = cand / name
        if folder.is_dir() and (marker is None or (folder / marker).is_file()):
            return folder
    raise DataUnavailable(
        f"the {name} data set was not found in ../shared/data (searched from {Path.cwd()}); "
        "set MIRRORSIM_SHARED_DATA to the folder that holds it"
    )
