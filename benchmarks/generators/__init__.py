"""Independent generators of recorded trials for the object-learning benchmarks.

Each module here exposes ``CASES`` (family names) and ``make_case(family, seed) -> dict``
(see ``msd_lab``) and imports nothing from mirrorsim, so that the learner is measured on
data its authors did not write.
"""
