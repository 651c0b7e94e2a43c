"""Coverage-guided fuzzing (atheris) of the JSON Lines readers: a corpus for ``ground learn``
and the ``dialogue --jsonl`` protocol.

The corpus reader may only raise :class:`mirrorsim.io.InputError` for the file as a whole;
a bad line is skipped with its line number and a reason. The dialogue must answer every
non-blank line with a JSON object and never raise. Run by ``fuzz/run.py``, or by hand::

    .venv/bin/python fuzz/fuzz_jsonl.py -max_total_time=60 fuzz/seeds/jsonl
"""

from __future__ import annotations

import io
import os
import sys
import tempfile

import atheris

with atheris.instrument_imports(include=["mirrorsim"]):
    from mirrorsim.io import InputError
    from mirrorsim.language.corpus import read_corpus
    from mirrorsim.language.dialogue import Candidate, Understanding, run_jsonl

_FD, PATH = tempfile.mkstemp(prefix="mirrorsim-fuzz-", suffix=".jsonl")
os.close(_FD)


class _Scene:
    """Three objects the dialogue can talk about, without images or a learned lexicon: the
    protocol's parsing and turn-taking are fuzzed, not the language model."""

    def understand(self, description, pointing=None):
        words = description.split()
        if not words:
            return Understanding(())
        if "unknown" in words:
            return Understanding((), unknown_words=("unknown",))
        n = 1 + len(words) % 3
        return Understanding(tuple(Candidate(i, 1.0 / n) for i in range(n)), ambiguous=n > 1)

    def name(self, index):
        return f"object {index}"

    def position(self, index):
        return (10.0 * index, 20.0)

    def after_action(self, verb, index):
        return self


def test_one_input(data: bytes) -> None:
    with open(PATH, "wb") as fh:
        fh.write(data)
    try:
        corpus = read_corpus(PATH, cache=False)
    except InputError as exc:
        assert exc.path == PATH, f"the error names {exc.path!r}, not the file"
    else:
        assert all(isinstance(n, int) and why for n, why in corpus.skipped), corpus.skipped
    lines = [
        line
        for line in io.TextIOWrapper(io.BytesIO(data), encoding="utf-8", errors="replace")
        if line.strip()
    ]
    replies: list[dict] = []
    run_jsonl(_Scene(), lines, replies.append)
    assert all(isinstance(r, dict) for r in replies)
    assert len(replies) >= len(lines), (len(replies), len(lines))


def main() -> None:
    atheris.Setup(sys.argv, test_one_input)
    try:
        atheris.Fuzz()
    finally:
        os.unlink(PATH)


if __name__ == "__main__":
    main()
