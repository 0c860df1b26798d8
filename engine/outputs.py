"""Output files written safely, and GIFs streamed to disk.

Every file the engine writes (PNG stills, MP4 and GIF clips, screenshots, the
demo's output, ``--export``, ``bench --out``) goes through :func:`safe_output`:
the data is written to a temporary file in the target's own directory, which is
renamed over the target (``os.replace``, atomic on one file system) only once
it is complete. A failure, Ctrl-C (``KeyboardInterrupt``) or any other exception
removes the temporary file and leaves a previous file under the final name
untouched; no half-written file ever carries the final name.

Unwritable targets become one-line :class:`OutputError` messages (a
:class:`~engine.formats.errors.GpuskinError`, so exit status 2 from the CLI):
permission denied, a path under a file, a name too long, a read-only file
system, ``/proc`` or ``/sys``.

:class:`GifStream` encodes a GIF frame by frame (one frame held at a time, so
memory stays bounded whatever the clip's length), with delays in whole
centiseconds of at least 2 (browsers play 0 and 1 as 10) that keep the clip's
real speed: clips above 50 fps are resampled to 50.
"""

from __future__ import annotations

import contextlib
import errno
import os
import sys
import tempfile
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path
from typing import IO, Any

import numpy as np

from engine.formats.errors import GpuskinError

#: File systems that are not for files (writes there fail in odd ways, or worse, succeed).
PSEUDO_ROOTS = (Path("/proc"), Path("/sys"), Path("/dev"))


class OutputError(GpuskinError):
    """An output file cannot be written (one line, exit status 2 from the CLI)."""


def _reason(exc: OSError) -> str:
    if isinstance(exc, PermissionError):
        return "permission denied"
    if exc.errno == errno.ENOTDIR:
        return "a parent of it is a file, not a directory"
    if exc.errno == errno.ENAMETOOLONG:
        return "name too long"
    if exc.errno == errno.EROFS:
        return "read-only file system"
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    if exc.errno == errno.EISDIR:
        return "is a directory"
    return exc.strerror or str(exc)


def output_error(path: str | os.PathLike, exc: OSError) -> OutputError:
    """The one-line :class:`OutputError` for an ``OSError`` raised writing ``path``."""
    return OutputError(f"{path}: cannot write: {_reason(exc)}")


def _on_pseudo_fs(path: Path) -> bool:
    try:
        resolved = path.resolve()
    except (OSError, RuntimeError):
        resolved = path.absolute()
    return any(resolved == root or root in resolved.parents for root in PSEUDO_ROOTS)


def prepare_directory(directory: str | os.PathLike, *, quiet: bool = False,
                      target: str | os.PathLike | None = None) -> Path:
    """Make sure ``directory`` exists (creating it and its parents, and saying so on
    stderr unless ``quiet``), or raise :class:`OutputError` (naming ``target``, the
    file to be written there, when given)."""
    d = Path(directory)
    name = target if target is not None else d
    if _on_pseudo_fs(d):
        raise OutputError(f"{name}: cannot write: {d} is not a place for files "
                          f"(/proc, /sys, /dev)")
    try:
        if d.is_dir():
            return d
        for parent in (d, *d.parents):
            if parent.exists() and not parent.is_dir():
                raise OutputError(f"{name}: cannot write: {parent} is a file, not a directory")
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(name, exc) from None
    if not quiet:
        print(f"created directory {d}", file=sys.stderr)
    return d


def check_target(path: str | os.PathLike, *, quiet: bool = False) -> Path:
    """Check early (before hours of rendering) that ``path`` can be written: its
    directory is created if missing (and said so), a temporary file is created
    and removed there. Raises :class:`OutputError`."""
    p = Path(path)
    if p.name in ("", ".", ".."):
        raise OutputError(f"{path}: cannot write: not a file name")
    try:
        if len(os.fsencode(p.name)) > 255:
            raise OSError(errno.ENAMETOOLONG, os.strerror(errno.ENAMETOOLONG))
        directory = prepare_directory(p.parent, quiet=quiet, target=path)
        if p.is_dir():
            raise OutputError(f"{path}: cannot write: is a directory")
        if len(os.fsencode(p.name)) > os.pathconf(directory, "PC_NAME_MAX"):
            raise OSError(errno.ENAMETOOLONG, os.strerror(errno.ENAMETOOLONG))
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".gpuskin-check-")
    except OSError as exc:
        raise output_error(path, exc) from None
    os.close(fd)
    os.unlink(tmp)
    return p


def _temporary_name(path: Path) -> Path:
    """A new, unused name beside ``path`` that keeps its suffix (writers such as
    ffmpeg pick the format from it)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem[:80]}.", suffix=
                               f".partial{path.suffix}")
    os.close(fd)
    return Path(tmp)


@contextlib.contextmanager
def safe_output(path: str | os.PathLike, *, quiet: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` when the block
    ends normally, delete it on any exception (``KeyboardInterrupt`` included).

    The temporary name ends with ``path``'s suffix. Its directory is created if
    missing (said on stderr unless ``quiet``). ``OSError`` from creating, writing
    (inside the block) or renaming becomes :class:`OutputError`.
    """
    target = check_target(path, quiet=quiet)
    try:
        tmp = _temporary_name(target)
    except OSError as exc:
        raise output_error(path, exc) from None
    try:
        try:
            yield tmp
            # mkstemp makes it 0600; a finished output gets the usual umask mode.
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, target)
        except OSError as exc:
            raise output_error(path, exc) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def safe_open(path: str | os.PathLike, mode: str = "w", *, quiet: bool = False,
              **kwargs: Any) -> Iterator[IO[Any]]:
    """``open()`` for writing, through :func:`safe_output` (``mode`` "w" or "wb")."""
    if mode not in ("w", "wb"):
        raise ValueError(f"mode: expected 'w' or 'wb', got {mode!r}")
    with safe_output(path, quiet=quiet) as tmp, open(tmp, mode, **kwargs) as f:
        yield f


def write_text(path: str | os.PathLike, text: str, *, quiet: bool = False) -> None:
    """Write ``text`` (UTF-8) to ``path`` safely."""
    with safe_open(path, "w", encoding="utf-8", quiet=quiet) as f:
        f.write(text)


def write_bytes(path: str | os.PathLike, data: bytes, *, quiet: bool = False) -> None:
    """Write ``data`` to ``path`` safely."""
    with safe_open(path, "wb", quiet=quiet) as f:
        f.write(data)


def save_image(path: str | os.PathLike, image: np.ndarray, *, quiet: bool = False) -> None:
    """Save an (H, W, 3 or 4) uint8 image as PNG/JPEG (by ``path``'s suffix) safely."""
    from PIL import Image

    pil = Image.fromarray(image)
    fmt = {".jpg": "JPEG", ".jpeg": "JPEG"}.get(Path(path).suffix.lower(), "PNG")
    if fmt == "JPEG" and pil.mode == "RGBA":
        pil = pil.convert("RGB")
    with safe_open(path, "wb", quiet=quiet) as f:
        pil.save(f, format=fmt)


def free_name(path: str | os.PathLike) -> Path:
    """``path`` if nothing is there, else the first ``stem-2.suffix``, ``stem-3.suffix``
    ... that is free."""
    p = Path(path)
    if not p.exists():
        return p
    k = 2
    while True:
        candidate = p.with_name(f"{p.stem}-{k}{p.suffix}")
        if not candidate.exists():
            return candidate
        k += 1


def write_mp4(tmp: Path, out: Path, fps: float | Fraction, images) -> None:
    """Encode ``images`` ((H, W, 3) uint8, even sizes) with ffmpeg (libx264, yuv420p)
    into ``tmp`` (a :func:`safe_output` name) at ``fps`` frames a second (a Fraction is
    written as that exact rational rate); a failing or missing ffmpeg is an
    :class:`OutputError` naming ``out``, never a file reported as written."""
    import imageio.v2 as imageio

    def failed(exc: Exception) -> OutputError:
        text = str(exc).strip().splitlines()
        return OutputError(f"{out}: ffmpeg failed: {text[0] if text else type(exc).__name__}")

    try:
        writer = imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", quality=8,
                                    macro_block_size=1, pixelformat="yuv420p")
    except Exception as exc:  # imageio/ffmpeg raise RuntimeError, OSError, ValueError
        raise failed(exc) from None
    try:
        for image in images:
            try:
                writer.append_data(image)
            except Exception as exc:
                raise failed(exc) from None
    except BaseException:
        with contextlib.suppress(Exception):
            writer.close()
        raise
    try:
        writer.close()
    except Exception as exc:
        raise failed(exc) from None


# -- GIF ----------------------------------------------------------------------------------

#: The shortest GIF frame delay browsers honour, in centiseconds.
MIN_DELAY_CS = 2


def gif_schedule(num_frames: int, fps: float) -> list[tuple[int, int]]:
    """Which of ``num_frames`` frames at ``fps`` a GIF keeps, with each kept frame's
    delay in centiseconds: ``[(frame, delay), ...]``.

    Frame k is due at ``round(100 k / fps)`` cs; a frame is kept when it is due at
    least :data:`MIN_DELAY_CS` after the last kept one, and each delay runs to the
    next kept frame (the last to the clip's end), so the delays sum to the clip's
    duration (real speed) and none is below 2 cs (above 50 fps frames are dropped).
    """
    if not fps > 0:
        raise ValueError(f"fps: must be > 0, got {fps}")
    due = [round(100 * k / fps) for k in range(num_frames + 1)]
    kept: list[int] = []
    for k in range(num_frames):
        if not kept or due[k] - due[kept[-1]] >= MIN_DELAY_CS:
            kept.append(k)
    if len(kept) > 1 and due[num_frames] - due[kept[-1]] < MIN_DELAY_CS:
        kept.pop()  # too close to the end: the previous frame runs to it
    out = []
    for i, k in enumerate(kept):
        end = due[kept[i + 1]] if i + 1 < len(kept) else due[num_frames]
        out.append((k, max(MIN_DELAY_CS, end - due[k])))
    return out


class GifStream:
    """Writes an animated GIF frame by frame to an open binary file.

    ``add(k, image)`` offers source frame ``k`` (0, 1, 2 ... in order) of a clip of
    ``num_frames`` frames at ``fps``; :meth:`wants` says whether frame ``k`` is kept
    (the caller may skip rendering the others). One frame is held until the next
    kept one arrives (its delay is known then), so memory is one frame whatever
    the length. Each frame gets its own 256-colour palette.
    """

    def __init__(self, f: IO[bytes], size: tuple[int, int], num_frames: int, fps: float,
                 *, loop: int = 0) -> None:
        self.f = f
        self.size = (int(size[0]), int(size[1]))
        self.schedule = dict(gif_schedule(num_frames, fps))
        self._pending: Any = None
        self._pending_delay = 0
        self.frames_written = 0
        w, h = self.size
        f.write(b"GIF89a" + w.to_bytes(2, "little") + h.to_bytes(2, "little") + b"\x00\x00\x00")
        # NETSCAPE2.0 application extension: loop count (0 = forever).
        f.write(b"\x21\xff\x0bNETSCAPE2.0\x03\x01" + int(loop).to_bytes(2, "little") + b"\x00")

    def wants(self, k: int) -> bool:
        return k in self.schedule

    def add(self, k: int, image: np.ndarray) -> None:
        """Offer frame ``k``: an (H, W, 3) uint8 image (ignored unless :meth:`wants`)."""
        if k not in self.schedule:
            return
        from PIL import Image

        if image.shape[1] != self.size[0] or image.shape[0] != self.size[1]:
            raise ValueError(f"image: expected {self.size[0]}x{self.size[1]}, got "
                             f"{image.shape[1]}x{image.shape[0]}")
        self._flush()
        self._pending = Image.fromarray(np.ascontiguousarray(image[..., :3])).quantize(256)
        self._pending_delay = self.schedule[k]

    def _flush(self) -> None:
        if self._pending is None:
            return
        from PIL import GifImagePlugin

        for chunk in GifImagePlugin.getdata(self._pending, duration=10 * self._pending_delay,
                                            include_color_table=True):
            self.f.write(chunk)
        self._pending = None
        self.frames_written += 1

    def close(self) -> None:
        """Write the last frame and the trailer."""
        self._flush()
        self.f.write(b";")
