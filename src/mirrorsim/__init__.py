"""mirrorsim: Bayesian human-robot interaction by motor simulation.

One set of internal models serves three purposes (Daniele Zambuto's thesis, "Bayesian approaches
to human-robot interaction"):

* :mod:`mirrorsim.learn` learns forward models by Bayesian inference (chapter 2);
* :mod:`mirrorsim.understand` re-enacts them in a particle filter to recognise a
  partner's goal-directed actions (chapter 3);
* :mod:`mirrorsim.language` grounds words in perception and uses them in dialogue
  (chapter 4).

:mod:`mirrorsim.gaussian` holds the Gaussian algebra (appendix A) that all of them use,
:mod:`mirrorsim.models` the internal models, and :mod:`mirrorsim.sim` the simulated world.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    #: The installed distribution's version (pyproject.toml), the one ``mirrorsim --version``
    #: prints and every JSON file the tool writes carries as ``"mirrorsim_version"``.
    __version__ = version("mirrorsim")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"
del PackageNotFoundError, version
