"""``python -m synmandex``: the command line (same as the ``synmandex`` script)."""

from __future__ import annotations

import sys

from synmandex.cli import main

if __name__ == "__main__":
    sys.exit(main())
