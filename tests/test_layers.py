"""The house's layers hold: data flows one way through ``engine/``.

    formats <- animation <- skinning <- gpu <- scene <- pipeline (demo, benchmarks)
            <- (viewer, commands, batch, cli)

Every ``import`` in every module (lazy ones inside functions included) is read
with :mod:`ast`; a module may import its own layer and the layers below it, never
one above. Only the GPU layer and above may import moderngl or glfw.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ENGINE = Path(__file__).resolve().parent.parent / "engine"

#: (module prefix, layer): the longest matching prefix decides.
LAYERS = {
    "engine.asset": 0,  # the neutral asset model every format feeds
    "engine.formats": 0,
    "engine.outputs": 0,  # safe writes: used from every layer, imports only formats.errors
    "engine.animation": 1,
    "engine.skinning": 2,
    "engine.gpu": 3,
    "engine.scene": 4,
    "engine.scenefile": 4,
    "engine.pipeline": 5,  # what the commands and batch share: scenes from files, bake ...
    "engine.demo": 5,
    "engine.benchmarks": 5,
    "engine.viewer": 6,
    "engine.commands": 6,
    "engine.batch": 6,
    "engine.cli": 6,
}
GPU_LIBRARIES = ("moderngl", "glfw", "glcontext")


def layer(module: str) -> int | None:
    best = None
    for prefix, n in LAYERS.items():
        if module == prefix or module.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, n)
    return None if best is None else best[1]


def module_name(path: Path) -> str:
    parts = path.relative_to(ENGINE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, package: str = "") -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``path``, a module of ``package``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            out.append((node.lineno, base))
    return out


def test_no_module_imports_a_layer_above_its_own():
    upward = []
    for path in sorted(ENGINE.rglob("*.py")):
        mod = module_name(path)
        own = layer(mod)
        if own is None:
            continue  # the package root (the public facade) and modules of no layer yet
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for line, target in imports(path, package):
            theirs = layer(target)
            if theirs is not None and theirs > own:
                upward.append(f"{path.relative_to(ENGINE.parent)}:{line}: {mod} imports {target}")
            if own < LAYERS["engine.gpu"] and target.split(".")[0] in GPU_LIBRARIES:
                upward.append(f"{path.relative_to(ENGINE.parent)}:{line}: {mod} imports {target}")
    assert not upward, "imports against the layer order:\n" + "\n".join(upward)


def test_batch_imports_no_command_module():
    found = []
    for path in sorted((ENGINE / "batch").rglob("*.py")):
        package = module_name(path).rpartition(".")[0]
        found += [f"{path.name}:{line}: {t}" for line, t in imports(path, package)
                  if t == "engine.commands" or t.startswith("engine.commands.")]
    assert not found, found


def test_the_walk_sees_imports_inside_functions(tmp_path):
    probe = ENGINE / "formats" / "motion.py"
    assert layer(module_name(probe)) == 0
    fake = tmp_path / "m.py"
    fake.write_text("def f():\n    from engine.scene import Scene\n    from .pose import x\n")
    assert imports(fake, "engine.animation") == [(2, "engine.scene"), (3, "engine.animation.pose")]


def test_importing_engine_imports_no_gpu_library():
    code = ("import sys, engine\n"
            "from engine import Scene, Placement, CpuSceneSkinner, load_scene, load_obj, load_bvh\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            f"{GPU_LIBRARIES!r} or m.startswith('engine.gpu')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
    code = ("import engine, sys\nengine.SceneRenderer, engine.create_headless\n"
            "print('moderngl' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "True"
