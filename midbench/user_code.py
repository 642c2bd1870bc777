"""Running a user's Python file (an agent file, an encoder file) with errors that name the file
and line: what both file formats share.

:func:`import_file` imports one; :func:`where` finds the line of an exception inside it;
:func:`noting_ctrl_c` tells a real Ctrl-C from a KeyboardInterrupt the code raises itself. The
caller passes its own error class (``AgentError``, ``EncoderError``), so users see one kind of error
per format.
"""

from __future__ import annotations

import importlib.util
import signal
import sys
import threading
import traceback
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType


def where(path: Path, error: BaseException) -> str:
    """``path:line`` of the deepest frame of ``error`` inside ``path``, or just the path."""
    lines = [f.lineno for f in traceback.extract_tb(error.__traceback__) if Path(f.filename) == path]
    return f"{path}:{lines[-1]}" if lines else str(path)


@contextmanager
def noting_ctrl_c():
    """A list that gets an entry when SIGINT (Ctrl-C) arrives inside the block, which it still
    interrupts: a KeyboardInterrupt with the list empty was raised by the code itself. Only the main
    thread receives signals, and with SIGINT ignored (evaluate's workers) none arrives."""
    pressed: list[int] = []
    previous = signal.getsignal(signal.SIGINT) if threading.current_thread() is threading.main_thread() else None
    if not callable(previous):
        yield pressed
        return

    def note(signum, frame):
        pressed.append(signum)
        previous(signum, frame)

    signal.signal(signal.SIGINT, note)
    try:
        yield pressed
    finally:
        signal.signal(signal.SIGINT, previous)


def import_file(path: str | Path, error: type[Exception], kind: str) -> tuple[Path, ModuleType]:
    """The resolved path and the imported module of a user's ``.py`` file (``kind``: "agent file",
    "encoder file"); ``error`` (with file and line) for a missing file, a syntax error, or anything
    its import raises, sys.exit() included. The file may import its neighbours."""
    path = Path(path).resolve()
    if not path.is_file():
        raise error(f"{kind} {path} does not exist")
    if path.suffix != ".py":
        raise error(f"{kind} {path} is not a Python file (.py)")
    spec = importlib.util.spec_from_file_location(f"midbench_user_{abs(hash(str(path)))}", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(path.parent))
    try:
        with noting_ctrl_c() as pressed:
            spec.loader.exec_module(module)
    except SyntaxError as raised:
        raise error(f"{path}:{raised.lineno}: syntax error: {raised.msg}") from None
    except (Exception, SystemExit, KeyboardInterrupt) as raised:
        if isinstance(raised, KeyboardInterrupt) and pressed:
            raise
        raise error(f"{where(path, raised)}: importing the {kind} raised {type(raised).__name__}: {raised}") from raised
    finally:
        sys.path.remove(str(path.parent))
    return path, module
