"""Loading GLSL from files: defines, ``#include`` and errors that point at the file.

Shaders live in ``shaders/compute/`` and ``shaders/raster/``; a wheel carries the
same tree as ``engine/_shaders`` (see pyproject's force-include), a checkout has
it at ``<repo>/shaders``. Each file starts with ``#version`` on line 1. Python
inserts its ``#define`` lines after it, then ``#line 2 0`` so the driver's line
numbers are the file's own. ``#include "name.glsl"`` (relative to the including
file, then to the shader root) is expanded recursively up to
:data:`MAX_INCLUDE_DEPTH`; each included file gets its own GLSL source-string
number through ``#line N S`` and, because Mesa 22 attributes some errors to the
previous source string, also a line base of ``k * LINE_BASE`` (file ``k``'s line
3 reads as line ``k * LINE_BASE + 3``); :class:`ShaderError` maps both back to
the file. The main file keeps its own numbers.

A compile error raises :class:`ShaderError` whose first line reads
``shaders/compute/skin.comp:41: error: ...`` followed by that source line; the
Mesa (``0:41(12): error:``), NVIDIA (``0(41) : error C0000:``) and AMD/Intel
(``ERROR: 0:41:``) log formats are understood.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import moderngl

from engine.formats.errors import GpuskinError
from engine.gpu import bindings

log = logging.getLogger(__name__)

MAX_INCLUDE_DEPTH = 8
#: line-number base of each included file (see the module docstring).
LINE_BASE = 100000

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
_LOG_FORMATS = (
    # Mesa: 0:41(12): error: message
    re.compile(r"^\s*(?P<src>\d+):(?P<line>\d+)\(\d+\):\s*(?P<kind>error|warning):\s*(?P<msg>.*)$"),
    # NVIDIA: 0(41) : error C1008: message
    re.compile(r"^\s*(?P<src>\d+)\((?P<line>\d+)\)\s*:\s*(?P<kind>error|warning)\s*\w*:\s*(?P<msg>.*)$"),
    # AMD / Intel on Windows: ERROR: 0:41: message
    re.compile(r"^\s*(?P<kind>ERROR|WARNING):\s*(?P<src>\d+):(?P<line>\d+):\s*(?P<msg>.*)$"),
)


class ShaderError(GpuskinError):
    """A shader that cannot be read, compiled or linked.

    Attributes:
        source: the shader file's display name (``shaders/compute/skin.comp``), or None.
        line: 1-based line in that file, or None (link errors).
    """

    def __init__(self, message: str, source: str | None = None, line: int | None = None):
        self.source = source
        self.line = line
        super().__init__(message)


def shader_root() -> Path:
    """The folder holding ``compute/`` and ``raster/``: the wheel's, else the checkout's."""
    import engine

    package = Path(engine.__file__).resolve().parent
    for candidate in (package / "_shaders", package.parent / "shaders"):
        if (candidate / "compute").is_dir():
            return candidate
    raise ShaderError(
        f"no shader folder: looked for {package / '_shaders'} and {package.parent / 'shaders'}"
    )


@dataclass
class ShaderSource:
    """One stage's preprocessed text.

    Attributes:
        text: what goes to the driver.
        files: display name of each GLSL source-string number (0 = the main file).
        lines: each file's own lines, for quoting in errors.
    """

    text: str
    files: list[str] = field(default_factory=list)
    lines: list[list[str]] = field(default_factory=list)

    def place(self, src: int, line: int) -> tuple[str, int, str]:
        """(file, line, that line's text) for a driver's (source string, line)."""
        if line > LINE_BASE:
            src, line = divmod(line, LINE_BASE)
        if 0 <= src < len(self.files):
            lines = self.lines[src]
            text = lines[line - 1] if 1 <= line <= len(lines) else ""
            return self.files[src], line, text
        return f"<source {src}>", line, ""


def _format_define(value: object) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    return str(value)


class _Preprocessor:
    def __init__(self, root: Path):
        self.root = root
        self.out = ShaderSource(text="")
        self.body: list[str] = []

    def display(self, path: Path) -> str:
        try:
            return str(path.relative_to(self.root.parent))
        except ValueError:
            return str(path)

    def add_file(self, path: Path, depth: int, chain: tuple[str, ...]) -> int:
        src = len(self.out.files)
        name = self.display(path)
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        self.out.files.append(name)
        self.out.lines.append(lines)
        start = 1 if depth == 0 else 0
        if depth == 0:
            self.body.append(f"#line 2 {src}")
        for number, raw in enumerate(lines[start:], start=start + 1):
            match = _INCLUDE.match(raw)
            if not match:
                if depth > 0 and raw.lstrip().startswith("#version"):
                    raise ShaderError(f"{name}:{number}: an included file has no #version",
                                      name, number)
                self.body.append(raw)
                continue
            target = match.group(1)
            found = self.resolve(path.parent, target)
            if found is None:
                raise ShaderError(f"{name}:{number}: #include \"{target}\": no such file "
                                  f"(looked in {self.display(path.parent)} and the shader root)",
                                  name, number)
            if depth + 1 > MAX_INCLUDE_DEPTH:
                raise ShaderError(f"{name}:{number}: #include nested deeper than "
                                  f"{MAX_INCLUDE_DEPTH} ({' -> '.join((*chain, target))})",
                                  name, number)
            child = len(self.out.files)
            self.body.append(f"#line {child * LINE_BASE + 1} {child}")
            self.add_file(found, depth + 1, (*chain, target))
            base = src * LINE_BASE if depth > 0 else 0
            self.body.append(f"#line {base + number + 1} {src}")
        return src

    def resolve(self, here: Path, target: str) -> Path | None:
        for base in (here, self.root):
            candidate = (base / target).resolve()
            if candidate.is_file():
                return candidate
        return None


def load_source(
    name: str | Path,
    defines: Mapping[str, object] | None = None,
    *,
    root: Path | None = None,
) -> ShaderSource:
    """Read shader ``name`` (e.g. ``"compute/skin.comp"``) with ``defines`` and includes.

    The binding indices of :mod:`engine.gpu.bindings` are always defined.
    """
    root = Path(root) if root is not None else shader_root()
    path = Path(name)
    if not path.is_absolute():
        path = root / path
    if not path.is_file():
        raise ShaderError(f"{path}: no such shader file")
    pre = _Preprocessor(root)
    first = path.read_text(encoding="utf-8").splitlines()[:1]
    display = pre.display(path)
    if not first or not first[0].lstrip().startswith("#version"):
        raise ShaderError(f"{display}:1: #version must be on line 1", display, 1)
    all_defines: dict[str, object] = dict(bindings.defines())
    all_defines.update(defines or {})
    pre.add_file(path, 0, (display,))
    header = [first[0].strip()]
    header += [f"#define {key} {_format_define(value)}" for key, value in all_defines.items()]
    pre.out.text = "\n".join(header + pre.body) + "\n"
    return pre.out


def _parse_log(message: str, source: ShaderSource) -> tuple[str, str | None, int | None]:
    """Rewrite the driver's log with file names; return (text, first file, first line)."""
    out: list[str] = []
    first: tuple[str, int] | None = None
    for raw in message.splitlines():
        for pattern in _LOG_FORMATS:
            match = pattern.match(raw)
            if match:
                file, line, text = source.place(int(match.group("src")), int(match.group("line")))
                kind = match.group("kind").lower()
                out.append(f"{file}:{line}: {kind}: {match.group('msg').strip()}")
                if text:
                    out.append(f"    {line} | {text.strip()}")
                if first is None and kind == "error":
                    first = (file, line)
                break
    if not out:
        return message.strip(), None, None
    if first is None:
        return "\n".join(out), None, None
    return "\n".join(out), first[0], first[1]


def _raise_compile_error(exc: Exception, stages: Mapping[str, ShaderSource]) -> None:
    message = str(exc)
    # moderngl prefixes each failing stage's log with its name and a ==== rule.
    chosen = None
    for stage, source in stages.items():
        if stage in message:
            chosen = source
            break
    if chosen is None:
        chosen = next(iter(stages.values()))
    if "Linker" in message or "link" in message.lower() and "compil" not in message.lower():
        names = ", ".join(s.files[0] for s in stages.values())
        raise ShaderError(f"{names}: link error:\n{message.strip()}") from None
    text, file, line = _parse_log(message, chosen)
    if file is None:
        text = f"{chosen.files[0]}: {text}"
    raise ShaderError(text, file, line) from None


def compute_shader(
    ctx: moderngl.Context,
    name: str,
    defines: Mapping[str, object] | None = None,
    *,
    root: Path | None = None,
) -> moderngl.ComputeShader:
    """Compile the compute shader file ``name`` (relative to the shader root)."""
    source = load_source(name, defines, root=root)
    try:
        return ctx.compute_shader(source.text)
    except moderngl.Error as exc:
        _raise_compile_error(exc, {"compute_shader": source})
        raise  # unreachable: _raise_compile_error always raises


def program(
    ctx: moderngl.Context,
    vertex: str,
    fragment: str,
    defines: Mapping[str, object] | None = None,
    *,
    root: Path | None = None,
) -> moderngl.Program:
    """Compile and link a vertex + fragment program from two shader files."""
    stages = {
        "vertex_shader": load_source(vertex, defines, root=root),
        "fragment_shader": load_source(fragment, defines, root=root),
    }
    try:
        return ctx.program(
            vertex_shader=stages["vertex_shader"].text,
            fragment_shader=stages["fragment_shader"].text,
        )
    except moderngl.Error as exc:
        _raise_compile_error(exc, stages)
        raise
