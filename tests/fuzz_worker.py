"""Runs fuzz cases for test_fuzz_files.py in a child process (which the test
starts with a timeout and a memory cap): ``python fuzz_worker.py LIST``, where
LIST names one case file per line. For each case it prints a ``start`` line,
then one JSON line with the outcome: ``gpuskin info`` (or the scene loader, for
``.toml``) run in-process, its exit status and what it wrote to stderr, or the
traceback of anything that escaped."""

from __future__ import annotations

import contextlib
import io
import json
import sys
import traceback
import warnings


def run_case(path: str) -> dict[str, object]:
    import engine
    from engine.cli import main

    err = io.StringIO()
    out = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            if path.endswith(".toml"):
                from engine.scenefile import read_spec

                status = 0
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", engine.LoadWarning)
                    try:
                        read_spec(path).load()
                    except engine.ParseError as exc:
                        print(exc, file=sys.stderr)
                        status = 2
            else:
                status = main(["info", path])
    except BaseException:  # noqa: BLE001 - everything that escapes is the finding
        return {"path": path, "status": None, "stderr": err.getvalue(),
                "traceback": traceback.format_exc()}
    return {"path": path, "status": status, "stderr": err.getvalue(), "traceback": None}


def main() -> None:
    with open(sys.argv[1], encoding="utf-8") as f:
        paths = f.read().splitlines()
    for path in paths:
        print(json.dumps({"start": path}), flush=True)
        print(json.dumps(run_case(path)), flush=True)


if __name__ == "__main__":
    main()
