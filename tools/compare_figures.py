"""Compare the figures of two report folders pixel for pixel (PNG, decoded) and frame for frame (GIF).

    python tools/compare_figures.py BEFORE_DIR AFTER_DIR

For every ``figures/*.png`` and ``figures/*.gif`` of BEFORE_DIR: the same pixels (RGBA arrays equal, so
a change of PNG encoding alone counts as the same) or how many pixels differ (per GIF: frames, and
the largest count of differing pixels in a frame). Prints one line per figure that differs and a
count; exits 1 if any differs or is missing.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageSequence


def frames(path: Path) -> list:
    with Image.open(path) as im:
        return [np.asarray(f.convert("RGBA")) for f in ImageSequence.Iterator(im)]


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    before, after = (Path(a) / "figures" for a in args)
    same, differ = 0, 0
    for f in sorted([*before.glob("*.png"), *before.glob("*.gif")]):
        g = after / f.name
        if not g.exists():
            print(f"{f.name}: missing in {after}")
            differ += 1
            continue
        a, b = frames(f), frames(g)
        if len(a) == len(b) and all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a, b)):
            same += 1
            continue
        differ += 1
        if len(a) != len(b) or any(x.shape != y.shape for x, y in zip(a, b)):
            print(f"{f.name}: {len(a)} frames {a[0].shape} against {len(b)} frames {b[0].shape}")
        else:
            counts = [int((np.abs(x.astype(int) - y.astype(int)).max(axis=2) > 0).sum()) for x, y in zip(a, b)]
            print(f"{f.name}: pixels differ in {sum(c > 0 for c in counts)} of {len(a)} frame(s), at most "
                  f"{max(counts)} of {a[0].shape[0] * a[0].shape[1]} in one")
    print(f"{same + differ} figures compared, {same} the same pixels, {differ} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
