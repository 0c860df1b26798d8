"""Regenerate the reference images: ``python tests/make_references.py [NAME ...]``.

Renders each scene of tests/render_scenes.py on the headless context and writes
tests/reference/<name>.png. Look at every image before committing it.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))


def main(names: list[str]) -> int:
    from PIL import Image
    from render_scenes import SCENES, render

    from engine.gpu.context import create_headless, describe

    ctx = create_headless()
    print(describe(ctx)["renderer"])
    out = HERE / "reference"
    out.mkdir(exist_ok=True)
    for name in names or list(SCENES):
        path = out / f"{name}.png"
        Image.fromarray(render(ctx, name)).save(path)
        print(f"wrote {path}")
    ctx.release()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
