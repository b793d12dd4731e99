"""Seeded text mutations for the fuzz tests of user files (descriptions, meshes)."""

from __future__ import annotations

import random
import re

HOSTILE = ["nan", "inf", "-1e308", "", "x", "1 2", "0 0 0 0 0", "../../../../etc/passwd", "/etc/passwd",
           "&amp;", "]]>", "\u00ff\u0000"]  # fmt: skip


def mutate(text: str, rng: random.Random) -> str:
    """``text`` with one to three seeded mutations."""
    for _ in range(rng.randint(1, 3)):
        how = rng.randrange(6)
        i = rng.randrange(len(text))
        if how == 0:  # cut a slice
            text = text[:i] + text[i + rng.randint(1, 40) :]
        elif how == 1:  # a number replaced
            nums = list(re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?", text))
            if nums:
                m = rng.choice(nums)
                text = text[: m.start()] + rng.choice(HOSTILE) + text[m.end() :]
        elif how == 2:  # a line duplicated
            lines = text.splitlines(keepends=True)
            k = rng.randrange(len(lines))
            text = "".join(lines[: k + 1] + lines[k:])
        elif how == 3:  # an attribute value replaced
            vals = list(re.finditer(r'="[^"]*"', text))
            if vals:
                m = rng.choice(vals)
                text = f'{text[: m.start()]}="{rng.choice(HOSTILE)}"{text[m.end() :]}'
        elif how == 4:  # truncated
            text = text[:i]
        else:  # random characters
            text = (
                text[:i] + "".join(chr(rng.randrange(1, 0x2FF)) for _ in range(rng.randint(1, 8))) + text[i:]
            )
    return text
