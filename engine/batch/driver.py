"""The client side of a batch: plan the inputs, submit one task per input to a Dask
cluster, and yield each input's result as it finishes."""

from __future__ import annotations

import contextlib
import os
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from engine.batch import tasks
from engine.batch.inputs import Input, Problem, discover, is_fresh, output_suffix, record_path
from engine.formats.errors import GpuskinError
from engine.pipeline.files import kind_of

#: How a model meets its skeleton (engine.animation.bindpose), for the scene kinds.
MODEL_OPTIONS = ("bind_frame", "model_scale", "model_offset", "up", "forward")
#: Options each kind takes (those of its subcommand), beyond ``model``/``out``/``force``.
OPTIONS: dict[str, frozenset[str]] = {
    "check": frozenset({"clip", "frames", "form", "workgroup_size", "packed_normals",
                        "unit_scale",
                        "spacing", "skin", *MODEL_OPTIONS}),
    "render": frozenset({"clip", "frame", "frames", "clamp", "size", "fps", "form", "axes",
                         "skeleton", "samples", "lod", "unit_scale", "spacing", "skin",
                         "ext", "camera", "eye", "target", *MODEL_OPTIONS}),
    "bake": frozenset({"clip", "frames", "fps", "skin", "unit_scale", "spacing", *MODEL_OPTIONS}),
    "info": frozenset(),
}
# files that name files outside their folder (off by default; see engine.formats.text)
OPTIONS = {kind: names | {"allow_outside_paths"} for kind, names in OPTIONS.items()}
STATUSES = ("ok", "failed", "error")


@dataclass
class Result:
    """One input's outcome.

    Attributes:
        path: the input file.
        status: ``ok``; ``failed`` (its check disagrees); ``error`` (it cannot be
            read, or its workers died twice running it).
        figures: what the subcommand reports for it (``gpuskin check --json``'s
            object for ``check``, ``gpuskin info --json``'s for ``info``).
        message: for an error, ``path:line: reason``.
        time: seconds the worker spent on it (0 when skipped).
        worker: the Dask worker's address.
        output: the file written under ``--out``.
        warnings: the loaders' ``warning:`` texts.
        skipped: its output was newer than its input and made by this gpuskin version
            with the same kind and options (its record under ``OUT/.gpuskin-batch``
            says so); ``figures`` are the stored ones.
    """

    path: str
    status: str
    figures: dict[str, Any] = field(default_factory=dict)
    message: str | None = None
    time: float = 0.0
    worker: str | None = None
    output: str | None = None
    warnings: list[str] = field(default_factory=list)
    skipped: bool = False

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def exit_status(results: Sequence[Result]) -> int:
    """0 when every result is ok, 2 when some input could not be read, else 1."""
    statuses = {r.status for r in results}
    return 2 if "error" in statuses else 1 if "failed" in statuses else 0


class Batch:
    """A planned batch: ``inputs`` (one task each) and ``problems`` (arguments that
    name no input; each becomes an error result).

    ``kind`` is one of ``check``, ``render``, ``bake``, ``info``, or a function
    ``fn(path, output, options) -> figures`` importable on the workers.
    """

    def __init__(self, kind: str | tasks.KindFunction, inputs: Sequence[str | os.PathLike[str]],
                 *, model: str | None = None, out: str | os.PathLike[str] | None = None,
                 force: bool = False, **options: Any) -> None:
        if isinstance(kind, str):
            if kind not in tasks.KINDS:
                raise GpuskinError(f"batch: unknown kind {kind!r}; expected one of "
                                   f"{', '.join(tasks.KINDS)}")
            unknown = sorted(set(options) - OPTIONS[kind])
            if unknown:
                raise GpuskinError(f"batch {kind}: unknown option {unknown[0]!r}")
        _validate(kind, options)
        if model is not None:
            model = os.fspath(model)
            if not os.path.isfile(model):
                raise GpuskinError(f"{model}: no such file")
            if kind_of(model) != "model":
                raise GpuskinError(f"--model {model}: BVH clips play on an OBJ model (a glTF "
                                   "file plays its own animations: give it as an input)")
            options["model"] = model
        if kind in ("render", "bake") and out is None:
            raise GpuskinError(f"batch {kind}: give --out DIR for what it writes")
        self.kind, self.model, self.force, self.options = kind, model, force, options
        self.out = None if out is None else os.fspath(out)
        if self.out is not None:  # one line now rather than one error per input later
            try:
                os.makedirs(self.out, exist_ok=True)
            except OSError as exc:
                raise GpuskinError(f"{self.out}: cannot make the folder: "
                                   f"{exc.strerror or exc}") from None
            if not os.access(self.out, os.W_OK | os.X_OK):
                raise GpuskinError(f"{self.out}: not writable")
        self.inputs: list[Input]
        self.problems: list[Problem]
        self.inputs, self.problems = discover(
            [os.fspath(p) for p in inputs], kind if isinstance(kind, str) else "check",
            model=model, out=self.out, suffix=_suffix(kind, options))

    def __len__(self) -> int:
        return len(self.inputs) + len(self.problems)

    def results(self, client=None, *, workers: int | None = None,
                connect: Callable[[], Any] | None = None) -> Iterator[Result]:
        """Every input's :class:`Result`: problems and skipped inputs first, then the
        tasks' as they finish. ``client`` is a ``distributed.Client``, or ``connect()``
        makes one once some input needs a task; without either a LocalCluster of
        ``workers`` processes is started for the batch and closed after it. Leaving
        the loop early cancels the tasks not yet started."""
        for p in self.problems:
            yield Result(p.path, "error", message=p.message)
        todo = []
        for inp in self.inputs:
            done = self._stored(inp)
            if done is None:
                todo.append(inp)
            else:
                yield done
        if not todo:
            return
        with contextlib.ExitStack() as stack:
            if client is None and connect is not None:
                client = connect()
            if client is None:
                from distributed import Client

                from engine.batch.cluster import local_cluster

                cluster = stack.enter_context(local_cluster(workers))
                client = stack.enter_context(Client(cluster))
            yield from self._submit(client, todo)

    def _record(self, inp: Input) -> str | None:
        return None if self.out is None or inp.output is None else record_path(self.out,
                                                                               inp.output)

    def _stored(self, inp: Input) -> Result | None:
        """The result kept from an earlier run: its output newer than its input and
        its record saying this version made it with these options (else None: redo)."""
        record = self._record(inp)
        if (self.force or inp.output is None or record is None
                or not is_fresh(inp.output, [inp.path, self.model])):
            return None
        figures = tasks.stored(self.kind, self.options, record)
        if figures is None:
            return None
        status = "failed" if figures.get("ok") is False else "ok"
        return Result(inp.path, status, figures, output=inp.output, skipped=True)

    def _submit(self, client, todo: list[Input]) -> Iterator[Result]:
        """Keep as many tasks in flight as the cluster has worker threads, no more: a
        worker then holds only the task it runs, and when it dies only that task is
        blamed (Dask counts a death against every task the worker held)."""
        from distributed import as_completed

        batch = uuid.uuid4().hex[:8]
        cwd = os.getcwd()
        name = self.kind if isinstance(self.kind, str) else "task"
        waiting = deque(enumerate(todo))
        running: dict[Any, Input] = {}
        flow = as_completed()
        slots = _Slots(client)

        def top_up() -> None:
            slots_now = slots()
            while waiting and len(running) < slots_now:
                i, inp = waiting.popleft()
                future = client.submit(tasks.execute, self.kind, inp.path, inp.output,
                                       self.options, cwd, record=self._record(inp),
                                       key=f"gpuskin-{name}-{batch}-{i}", pure=False)
                running[future] = inp
                flow.add(future)

        try:
            top_up()
            for future in flow:
                inp = running.pop(future)
                if future.status == "finished":
                    result = Result(**future.result())
                else:
                    result = Result(inp.path, "error", message=_lost(inp.path, future.exception()))
                future.release()
                top_up()
                yield result
        finally:
            left = [f for f in running if not f.done()]
            if left:
                client.cancel(left)


class _Slots:
    """The cluster's worker threads (at least 1), asked of the scheduler at most once
    a second: workers come and go (a restart, an autoscaler)."""

    def __init__(self, client) -> None:
        self.client, self.when, self.count = client, -1.0, 1

    def __call__(self) -> int:
        now = time.monotonic()
        if now - self.when >= 1.0:
            workers = self.client.scheduler_info().get("workers", {})
            self.count = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
            self.when = now
        return self.count


def run(kind: str | tasks.KindFunction, inputs: Sequence[str | os.PathLike[str]],
        client=None, **options: Any) -> Iterator[Result]:
    """Run ``kind`` over ``inputs`` (files, folders searched recursively, globs) and
    yield each input's :class:`Result` as it finishes.

    ``options`` are ``model``, ``out``, ``force``, ``workers`` (for the LocalCluster
    started when ``client`` is None) and the subcommand's own options
    (``frames=200``, ``size=(640, 360)`` ...). Raises ``GpuskinError`` for options no
    input could run with; a bad input is a result, never an exception.
    """
    workers = options.pop("workers", None)
    return Batch(kind, inputs, **options).results(client, workers=workers)


def _lost(path: str, exc: BaseException | None) -> str:
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        tries = getattr(exc, "allowed_failures", None)
        times = f"{tries + 1} times" if isinstance(tries, int) else "repeatedly"
        return f"{path}: skipped: the worker running it died {times}"
    return f"{path}: lost: {type(exc).__name__}: {exc}"


def _suffix(kind: str | tasks.KindFunction, options: dict[str, Any]) -> str:
    if kind == "render":
        ext = options.get("ext") or (".mp4" if options.get("frames") else ".png")
        return ext if ext.startswith(".") else f".{ext}"
    return output_suffix(kind if isinstance(kind, str) else "task")


def _validate(kind: str | tasks.KindFunction, options: dict[str, Any]) -> None:
    from engine.pipeline.files import check_skin, check_spacing, parse_unit_scale

    if "unit_scale" in options:
        options["unit_scale"] = parse_unit_scale(options["unit_scale"])
    if options.get("spacing") is not None:
        options["spacing"] = check_spacing(float(options["spacing"]))
    check_skin(options.get("skin"))
    if options.get("clip") == "all":
        raise GpuskinError("--clip all: bake writes every clip of one input; a batch takes "
                           "one clip of each (name it, or its index)")
    frames = options.get("frames")
    if kind == "check" and frames is not None and int(frames) < 1:
        raise GpuskinError(f"--frames: must be >= 1, got {frames}")
    if kind == "bake":
        if frames is None:
            raise GpuskinError("batch bake: --frames A:B[:STEP] is required")
        from engine.pipeline.bake import check_fps, check_frames

        options["frames"] = check_frames(frames)
        if options.get("fps") is not None:
            options["fps"] = check_fps(float(options["fps"]))
    if kind == "render":
        from engine.pipeline.render import IMAGE, VIDEO

        if int(options.get("frame", 0)) < 0:
            raise GpuskinError(f"--frame: must be >= 0, got {options['frame']}")
        if frames is not None and frames != "all":
            a, b = (int(v) for v in frames)
            if a < 0 or b <= a:
                raise GpuskinError(f"--frames: need 0 <= A < B, got {a}:{b}")
            options["frames"] = (a, b)
        if options.get("fps") is not None:
            from engine.pipeline.bake import check_fps

            options["fps"] = check_fps(float(options["fps"]))
        suffix = _suffix(kind, options)
        allowed = VIDEO if frames else IMAGE
        if suffix.lower() not in allowed:
            raise GpuskinError(f"--ext: {'--frames writes' if frames else 'one frame is'} "
                               f"{' or '.join(allowed)}, got {suffix}")
