"""Validated readers and atomic writers shared by every wing.

Errors in user input are raised as :class:`InputError`, which names the file, the line
(1-based, the header being line 1) and the field, and says what was expected and what was
found. The command line turns it into a message and exit code 2.

Writers go through a temporary file in the destination folder and ``os.replace``, so a
crash never leaves a half-written model or result behind.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "InputError",
    "atomic_write",
    "atomic_write_text",
    "atomic_write_json",
    "stamp_version",
    "stamp_json_file",
    "VERSION_KEY",
    "read_json",
    "read_text",
    "CsvTable",
    "check_out_folder",
    "read_csv_table",
    "to_jsonable",
]


class InputError(ValueError):
    """Bad user input: names where it is and what was expected.

    Parameters
    ----------
    message : str
        What is wrong and what was expected.
    path : str or Path, optional
        The file.
    line : int, optional
        1-based line number in the file (for CSV, the header is line 1).
    field : str, optional
        The column or key.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | os.PathLike[str] | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.path = None if path is None else str(path)
        self.line = line
        self.field = field
        self.detail = message
        where = []
        if self.path is not None:
            where.append(self.path)
        if line is not None:
            where.append(f"line {line}")
        if field is not None:
            where.append(f"field '{field}'")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


def check_out_folder(path: str | os.PathLike[str], *, field: str = "--out") -> Path:
    """Check, before any work, that ``path`` can be (or is) a folder to write into.

    Nothing is created. Returns ``path`` as a Path.

    Raises
    ------
    InputError
        If ``path`` is an existing file, or a file stands where one of its parent folders
        would go, or the nearest existing parent is not writable (field ``field``).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"expected a folder, found a file: {path}", field=field)
    parent = path
    while not parent.exists():
        if parent.parent == parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise InputError(
            f"cannot make the folder {path}: {parent} is a file, not a folder", field=field
        )
    if parent.exists() and not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"cannot write into {parent} (permission denied)", field=field)
    return path


@contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[Any]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, encoding=None if "b" in mode else "utf-8") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_write(path) as fh:
        fh.write(text)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars and arrays (recursively) to plain JSON types; NaN to None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


#: The top-level key of every JSON object written by :func:`atomic_write_json`: the version
#: of mirrorsim that wrote it. Readers accept files with or without it.
VERSION_KEY = "mirrorsim_version"


def stamp_version(obj: Any) -> Any:
    """``obj`` with ``"mirrorsim_version"`` first at its top level, if it is a mapping.

    A version already there (a file read and written again) is replaced by this one; lists
    and scalars are returned unchanged (they have no top level to carry it).
    """
    if not isinstance(obj, Mapping):
        return obj
    from mirrorsim import __version__

    return {VERSION_KEY: __version__, **{k: v for k, v in obj.items() if k != VERSION_KEY}}


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2) -> None:
    """Write ``obj`` as JSON atomically; numpy values are converted, NaN becomes null.

    A mapping gets ``"mirrorsim_version"`` (the writing package's version) as its first
    key, see :func:`stamp_version`.
    """
    atomic_write_text(path, json.dumps(to_jsonable(stamp_version(obj)), indent=indent) + "\n")


def stamp_json_file(path: str | os.PathLike[str]) -> None:
    """Stamp the version into a JSON file that code outside the shared writer wrote.

    For the files of self-contained modules that import nothing from mirrorsim (the teacher
    styles' ``truth.json``): the file is read and written again, atomically, through
    :func:`atomic_write_json`, with ``"mirrorsim_version"`` first; a file whose top level is
    not an object is left as it is.
    """
    doc = read_json(path)
    if isinstance(doc, Mapping):
        atomic_write_json(path, doc)


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON file, raising :class:`InputError` with the line of a syntax error."""
    path = Path(path)
    text = read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"invalid JSON: {exc.msg} (column {exc.colno})", path=path, line=exc.lineno
        ) from None
    except (ValueError, RecursionError) as exc:  # a number too long for int(), deep nesting
        raise InputError(f"invalid JSON: {_short(exc)}", path=path) from None


def _short(exc: BaseException, limit: int = 160) -> str:
    text = str(exc) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_text(path: str | os.PathLike[str]) -> str:
    """A UTF-8 text file's content (a leading byte-order mark dropped).

    Raises
    ------
    InputError
        The file is missing, cannot be read, or is not UTF-8 text (naming the line of the
        first byte that is not).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError("file not found", path=path) from None
    except IsADirectoryError:
        raise InputError("expected a file, found a folder", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(
            f"not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start}; "
            "expected a text file",
            path=path,
            line=line,
        ) from None


@dataclass(frozen=True)
class CsvTable:
    """Numeric columns read from a CSV file.

    Attributes
    ----------
    path : Path
    columns : dict[str, ndarray]
        One float array (or str array for text columns) per column, all of length n.
    lines : ndarray of int, shape (n,)
        The 1-based file line of each row, for error messages.
    """

    path: Path
    columns: dict[str, np.ndarray]
    lines: np.ndarray

    def __len__(self) -> int:
        return int(self.lines.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def error(self, row: int, message: str, field: str | None = None) -> InputError:
        """An :class:`InputError` pointing at data row ``row`` (0-based)."""
        return InputError(message, path=self.path, line=int(self.lines[row]), field=field)


def _rows(reader: Any, path: Path) -> Iterator[tuple[int, list[str]]]:
    """(first file line, fields) of each record after the header; a record may span lines
    (a quoted newline), so the line is counted from the reader, not from the records."""
    first = reader.line_num + 1
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:  # a NUL byte, a field over csv's size limit
            raise InputError(f"not a CSV line: {_short(exc)}", path=path, line=first) from None
        yield first, row
        first = reader.line_num + 1


def read_csv_table(
    path: str | os.PathLike[str],
    required: Sequence[str],
    optional: Sequence[str] = (),
    text: Sequence[str] = (),
    unseen: Sequence[str] = (),
) -> CsvTable:
    """Read a CSV file with a header, checking columns and values.

    Parameters
    ----------
    path : path of the file
    required : columns that must be present
    optional : columns that may be present
    text : among these, the columns that hold text (labels, ids); all others must be
        finite numbers
    unseen : among the numeric columns, those where an empty cell or ``nan`` means "not
        measured" and is read as NaN (a tracker that lost the hand); infinities stay errors

    Raises
    ------
    InputError
        Missing file or columns, an empty table, a short row, a value that is not a finite
        number; each names the file, line and field.
    """
    path = Path(path)
    fh = io.StringIO(read_text(path), newline="")
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise InputError(
                "the file is empty; expected a header line", path=path, line=1
            ) from None
        except csv.Error as exc:
            raise InputError(f"not a CSV header: {_short(exc)}", path=path, line=1) from None
        header = [h.strip() for h in header]
        missing = [c for c in required if c not in header]
        if missing:
            raise InputError(
                f"missing column(s) {', '.join(missing)}; expected a header with "
                f"{','.join(required)} (found {','.join(header)})",
                path=path,
                line=1,
            )
        wanted = [c for c in (*required, *optional) if c in header]
        pos = {c: header.index(c) for c in wanted}
        values: dict[str, list[Any]] = {c: [] for c in wanted}
        lines: list[int] = []
        for lineno, row in _rows(reader, path):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) < len(header):
                raise InputError(
                    f"expected {len(header)} fields, found {len(row)}", path=path, line=lineno
                )
            for c in wanted:
                cell = row[pos[c]].strip()
                if c in unseen and (not cell or cell.lower() == "nan"):
                    values[c].append(math.nan)
                    continue
                if c in text:
                    if not cell:
                        raise InputError("empty value", path=path, line=lineno, field=c)
                    values[c].append(cell)
                    continue
                try:
                    v = float(cell)
                except ValueError:
                    raise InputError(
                        f"expected a number, found {cell!r}", path=path, line=lineno, field=c
                    ) from None
                if not math.isfinite(v):
                    raise InputError(
                        f"expected a finite number, found {cell!r}", path=path, line=lineno, field=c
                    )
                values[c].append(v)
            lines.append(lineno)
    if not lines:
        raise InputError("no data rows after the header", path=path, line=2)
    cols = {
        c: (
            np.asarray(v, dtype=object if c in text else float)
            if c in text
            else np.asarray(v, dtype=float)
        )
        for c, v in values.items()
    }
    return CsvTable(path, cols, np.asarray(lines, dtype=int))
