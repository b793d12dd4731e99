"""Child processes that die with their parent.

A process pool worker or a CoACD child that outlives a killed job keeps its memory (about
600 MB for a generation worker) and its CPU until someone kills it by hand. On Linux
:func:`die_with_parent` asks the kernel to send ``SIGKILL`` when the parent dies
(``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread polls the parent's pid and exits the
process when it changes. Pool workers call it in their initialiser
(``ProcessPoolExecutor(initializer=die_with_parent)``); a fresh interpreter started with
``python -c`` runs :data:`CHILD_PRELUDE`, the same function's source, first.
"""

from __future__ import annotations

import inspect


def die_with_parent(parent_pid: int | None = None, poll_s: float = 1.0) -> None:
    """Make this process end when its parent (``parent_pid``, default the current parent)
    ends; returns at once. Exits now if the parent is already gone (its pid changed).

    Self-contained (imports inside) so that :data:`CHILD_PRELUDE` can run its source in an
    interpreter that does not import synmandex.
    """
    import os
    import signal
    import sys
    import threading

    expected = os.getppid() if parent_pid is None else parent_pid
    armed = False
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0  # 1: PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != expected:  # the parent died before the signal was armed
        os._exit(1)
    if armed:
        return

    def watch() -> None:
        import time

        while os.getppid() == expected:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


#: Python source that defines :func:`die_with_parent` and calls it for the process whose pid
#: is in the ``SYNMANDEX_PARENT_PID`` environment variable (else the current parent).
CHILD_PRELUDE = (
    inspect.getsource(die_with_parent)
    + "import os as _os\n"
    + "die_with_parent(int(_os.environ['SYNMANDEX_PARENT_PID']) "
    + "if 'SYNMANDEX_PARENT_PID' in _os.environ else None)\n"
)
