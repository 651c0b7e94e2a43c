"""The ``mirrorsim ground`` command group, shared by the language modules.

``cli_learning`` (corpus, perceive, learn) and ``cli_use`` (understand, describe) add their
commands to :data:`ground` in their ``register`` functions.
"""

import typer

ground = typer.Typer(
    help="Grounded language: corpora, perception, lexicon learning and use.", no_args_is_help=True
)
