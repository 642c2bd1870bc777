"""The root of a MidBench clone, not a package.

Python imports this file as ``midbench`` when its working directory (or a script's) holds the clone
as a folder named ``midbench`` (``git clone ... midbench``, then Python from the folder above it):
it then imports the installed MidBench in its place, or says that none is installed. Without it,
under an editable install, the folder was an empty namespace package and ``gym.make("MidNav-v0")``
said the env did not exist. (Made for the first import from one thread: threads that import
``midbench`` at the same moment may see this module for the installed one.) pytest imports it too,
as a package named after the folder; under any name but ``midbench`` it does nothing
(``--import-mode=append`` in pyproject.toml keeps the folder above out of the front of sys.path).
"""

import importlib
import os
import sys

_CLONE = os.path.dirname(os.path.abspath(__file__))


def _import_the_installed_midbench() -> None:
    """Import ``midbench`` with the folder above this clone left out of the path: the installed
    package takes this module's place in ``sys.modules``, which the running import then returns."""
    above = os.path.realpath(os.path.dirname(_CLONE))
    saved = sys.path[:]
    sys.path[:] = [entry for entry in saved if os.path.realpath(entry or os.curdir) != above]
    del sys.modules[__name__]
    try:
        importlib.import_module("midbench")
    except ModuleNotFoundError as error:
        if error.name != "midbench":
            raise
        raise ImportError(f"{_CLONE} is a clone of MidBench, which is not installed: install it (pip install -e "
                          f"{_CLONE}, the README's set-up) or run Python where no folder named midbench is") from None
    finally:
        sys.path[:] = saved


if __name__ == "midbench":  # under another name (pytest imports the root as a package of the folder's name): inert
    _import_the_installed_midbench()
