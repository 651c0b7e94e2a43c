"""The real data sets (MUSK1, GRE3D3, kinect-card): where they are, and fetching them.

Each data set has an entry in :data:`REGISTRY`: its files with their source URL and SHA-256,
its licence and how to cite it. :func:`fetch` downloads a data set with pooch into the user's
cache folder (``$MIRRORSIM_DATA`` overrides it, default ``pooch.os_cache("mirrorsim")``) and
verifies every file's hash; ``$MIRRORSIM_DATA_MIRROR`` (a base URL, ``file://`` allowed) takes
the files from a mirror laid out as ``BASE/NAME/FILE`` instead of their sources, as the tests
do with a mirror made from ``../shared/data``.

:func:`shared_data` finds a data set the same way for every caller, in order: in
``$MIRRORSIM_SHARED_DATA``, in the cache, in ``shared/data`` beside the current folder or any
folder above it, and beside the package's source tree (an editable install). Experiments that
need a data set raise :class:`DataUnavailable` when it is absent; the demo reports them as
skipped, with the reason and the command that fetches it.

The hashes are those of the files as the project keeps them (the sources' line endings
normalised to ``\\n``); a file marked ``normalise_newlines`` is normalised after download and
then verified, so a source with ``\\r`` line ends gives the same bytes.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any
from urllib.parse import unquote, urlparse

__all__ = [
    "REGISTRY",
    "DataFile",
    "DataSet",
    "DataUnavailable",
    "data_home",
    "fetch",
    "is_complete",
    "shared_data",
    "shared_data_root",
]


class DataUnavailable(FileNotFoundError):
    """A real data set that an experiment or benchmark needs is not on this machine."""


@dataclass(frozen=True)
class DataFile:
    """One file of a data set: its name here, its source URL and SHA-256 (of the kept bytes)."""

    name: str
    url: str
    sha256: str
    normalise_newlines: bool = False


@dataclass(frozen=True)
class DataSet:
    """A data set: its files, licence, citation, and whether it may be fetched."""

    name: str
    description: str
    files: tuple[DataFile, ...]
    licence: str
    cite: str
    source: str
    fetchable: bool = True
    note: str = ""
    marker: str = field(default="")

    def __post_init__(self) -> None:
        if not self.marker:
            object.__setattr__(self, "marker", self.files[0].name)


_MISVM = "https://raw.githubusercontent.com/garydoranjr/misvm/master"
_EACH = "https://raw.githubusercontent.com/ThiagoCF05/EACH-GRE/master/GRE3D3"
_INTENT = "https://github.com/intelligent-control-lab/Intent_Traj_Prediction"

#: Every data set the project uses, by name.
REGISTRY: Mapping[str, DataSet] = MappingProxyType(
    {
        "musk1": DataSet(
            "musk1",
            "MUSK 'clean1': 92 molecules (bags), 476 conformations, 166 features; the classic "
            "multiple-instance benchmark (benchmarks/language_learning.py)",
            (
                DataFile(
                    "musk1.data",
                    f"{_MISVM}/example/musk1.data",
                    "59e3be669d645a72b2de7e7baa21e7d4e537be918e4320e8dea6aadc9227f379",
                    True,
                ),
                DataFile(
                    "musk1.names",
                    f"{_MISVM}/example/musk1.names",
                    "c7c535d6522cf7f6477f5944c976a26f6fa7abf3497e3cec3c704f3adb5e3078",
                    True,
                ),
                DataFile(
                    "LICENSE-misvm",
                    f"{_MISVM}/LICENSE",
                    "92e199c644a75008da3dcc2c71f2e48e95d0c1e82300a9e2c2d0f5d36b3de695",
                    True,
                ),
            ),
            licence="UCI Machine Learning Repository (CC BY 4.0); this copy from misvm, BSD-3-Clause",
            cite="Dietterich, Lathrop and Lozano-Perez (1997), Solving the multiple instance "
            "problem with axis-parallel rectangles, Artificial Intelligence 89",
            source="garydoranjr/misvm, folder example/",
        ),
        "gre3d3": DataSet(
            "gre3d3",
            "GRE3D3 referring expressions: 20 scenes of three objects, 630 descriptions by 63 "
            "people (experiments gre3d3, gre3d3-lexicon)",
            (
                DataFile(
                    "descriptions.xml",
                    f"{_EACH}/gre3d3_descricoes.xml",
                    "fe80d7df5d32463480470d81ef734813180befdf9d97efe988a8988b61046f38",
                    True,
                ),
                DataFile(
                    "scenes.csv",
                    f"{_EACH}/dominios.csv",
                    "563dca302c99879fe5d31da8b75f58b41c1a0643c87213e953eb65a9cf569041",
                    True,
                ),
                DataFile(
                    "participants.csv",
                    f"{_EACH}/locutores.csv",
                    "24d29f1df50c6b74cfdcaa636c339a7bff8a9070d5e7aa344b30a80e9bacbdd9",
                    True,
                ),
            ),
            licence="released by its authors for research use",
            cite="Viethen and Dale (2008), The use of spatial relations in referring expression "
            "generation, INLG 2008",
            source="ThiagoCF05/EACH-GRE, folder GRE3D3/",
        ),
        "kinect-card": DataSet(
            "kinect-card",
            "604 recordings of one person's right hand (Kinect V2, 20 Hz), 12 actions of a "
            "card-making task, in the DEMOS.csv layout (issue 9)",
            (
                DataFile(
                    "actor_a.csv",
                    f"{_INTENT} (data/human_kinect.pkl, converted from centimetres)",
                    "2bf69d2e0d19a472b7d597f37c3ea4f93006a220f04b9ea73e723234bd820aeb",
                ),
            ),
            licence="none stated by the source repository",
            cite="Adaptable Human Intention and Trajectory Prediction for Human-Robot "
            "Collaboration, arXiv 1909.05089",
            source="intelligent-control-lab/Intent_Traj_Prediction, data/human_kinect.pkl",
            fetchable=False,
            note="the source states no licence and stores a pickle, which mirrorsim converts "
            "nowhere; use a copy you were given (MIRRORSIM_SHARED_DATA) or a mirror",
        ),
    }
)


def data_home() -> Path:
    """The cache folder of fetched data sets (``$MIRRORSIM_DATA`` or the user's cache)."""
    env = os.environ.get("MIRRORSIM_DATA")
    if env:
        return Path(env).expanduser()
    import pooch

    return Path(pooch.os_cache("mirrorsim"))


def _dataset(name: str) -> DataSet:
    try:
        return REGISTRY[name]
    except KeyError:
        raise DataUnavailable(f"unknown data set {name!r}; known: {', '.join(REGISTRY)}") from None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def is_complete(name: str, folder: Path) -> bool:
    """Whether ``folder`` holds every file of data set ``name`` with the registered hash."""
    ds = _dataset(name)
    return all(
        (folder / f.name).is_file() and _sha256(folder / f.name) == f.sha256 for f in ds.files
    )


def _file_downloader(
    url: str, output_file: Any, pooch_obj: Any, check_only: bool = False
) -> bool | None:
    """pooch downloader for ``file://`` URLs (a local mirror)."""
    src = Path(unquote(urlparse(url).path))
    if check_only:
        return src.is_file()
    if not src.is_file():
        raise FileNotFoundError(f"no such file in the mirror: {src}")
    if hasattr(output_file, "write"):
        output_file.write(src.read_bytes())
    else:
        shutil.copyfile(src, output_file)
    return None


def fetch(name: str, *, mirror: str | None = None, progressbar: bool = False) -> Path:
    """Download data set ``name`` into :func:`data_home` and verify it; returns its folder.

    Parameters
    ----------
    name : str
        A key of :data:`REGISTRY`.
    mirror : str, optional
        A base URL laid out as ``BASE/NAME/FILE`` (default ``$MIRRORSIM_DATA_MIRROR``, else the
        files' sources).
    progressbar : bool
        Show pooch's download bar.

    Raises
    ------
    DataUnavailable
        For an unknown or not redistributable data set, a download that fails, or a file whose
        SHA-256 differs from the registry's (the file is removed, nothing half-fetched stays).
    """
    import pooch

    pooch.get_logger().setLevel("WARNING")  # it logs every hash it was not given
    ds = _dataset(name)
    mirror = mirror or os.environ.get("MIRRORSIM_DATA_MIRROR")
    if not ds.fetchable and not mirror:
        raise DataUnavailable(f"{name} cannot be fetched: {ds.note}")
    folder = data_home() / name
    folder.mkdir(parents=True, exist_ok=True)
    for f in ds.files:
        target = folder / f.name
        if target.is_file() and _sha256(target) == f.sha256:
            continue
        url = f"{mirror.rstrip('/')}/{name}/{f.name}" if mirror else f.url
        downloader = _file_downloader if url.startswith("file://") else None
        part = folder / f"{f.name}.part"
        try:
            pooch.retrieve(  # verified below, after the line ends are normalised
                url,
                known_hash=None,
                fname=part.name,
                path=folder,
                downloader=downloader,
                progressbar=progressbar,
            )
        except Exception as exc:  # pooch raises requests', ValueError (hash) and OS errors
            part.unlink(missing_ok=True)
            raise DataUnavailable(f"fetching {name}/{f.name} from {url} failed: {exc}") from None
        if f.normalise_newlines:
            data = part.read_bytes().replace(b"\r\n", b"\n").replace(b"\r", b"\n")
            part.write_bytes(data)
        got = _sha256(part)
        if got != f.sha256:
            part.unlink(missing_ok=True)
            raise DataUnavailable(
                f"{name}/{f.name} from {url} has SHA-256 {got}, expected {f.sha256}; "
                "the file was removed"
            )
        part.chmod(0o644)
        os.replace(part, target)
    return folder


def _candidates() -> list[Path]:
    out: list[Path] = []
    env = os.environ.get("MIRRORSIM_SHARED_DATA")
    if env:
        out.append(Path(env))
    out.append(data_home())
    here = Path.cwd().resolve()
    for folder in (here, *here.parents):
        out.append(folder / "shared" / "data")
        out.append(folder.parent / "shared" / "data")
    src = Path(__file__).resolve()
    for folder in src.parents:
        out.append(folder / "shared" / "data")
    return out


def shared_data_root() -> Path | None:
    """The folder holding the project's copy of the data sets, or None when there is none."""
    for cand in _candidates():
        if cand.is_dir() and cand != data_home():
            return cand
    return None


def shared_data(name: str, marker: str | None = None) -> Path:
    """The folder of data set ``name`` (``"gre3d3"``, ``"musk1"``, ``"kinect-card"``).

    Parameters
    ----------
    name : the data set's folder name
    marker : a file that must exist in it (default: any content)

    Raises
    ------
    DataUnavailable
        With the places searched and how to fetch it, when the data set is not found.
    """
    for cand in _candidates():
        folder = cand / name
        if folder.is_dir() and (marker is None or (folder / marker).is_file()):
            return folder
    how = (
        f"run `mirrorsim data fetch {name}`, or set"
        if name in REGISTRY and REGISTRY[name].fetchable
        else "set"
    )
    raise DataUnavailable(
        f"the {name} data set was not found in the cache ({data_home()}) nor in "
        f"../shared/data (searched from {Path.cwd()}); {how} MIRRORSIM_SHARED_DATA to the "
        "folder that holds it"
    )
