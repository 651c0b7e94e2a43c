"""Studies beyond one run: sweeps of experiments over seeds and settings, and batch work.

Every unit of work is a task with a content hash of its inputs; its result is stored under that
hash, so a rerun resumes where the last one stopped and a worker that dies loses only the task it
was running. The tasks run on Dask distributed: a ``LocalCluster`` on this machine by default, or
any running cluster given by its scheduler address (:mod:`mirrorsim.studies.executor`).

- :mod:`mirrorsim.studies.sweep`: plan the (seed, setting) tasks of an experiment and run them.
- :mod:`mirrorsim.studies.aggregate`: mean and 95 % intervals of every figure, plots, a report.
- :mod:`mirrorsim.studies.batch`: recognise a folder of recordings, one task per recording.
"""
