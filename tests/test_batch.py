"""``gpuskin batch`` and ``engine.batch``: one task per input on a Dask cluster.

One LocalCluster of 2 worker processes serves the module (the command's own
default LocalCluster is started once more, with 1 worker). The clips are the
demo motions cut short, written as BVH files; one more file is broken.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from engine.batch import Batch, Result, discover, exit_status, run, tasks
from engine.batch.inputs import RECORDS, is_fresh, record_path
from engine.cli import main

BROKEN_LINE = 4
FRAMES = 8


def _clip(name: str, frames: int) -> str:
    from engine.demo import motions

    pos, rot, ft = motions.GENERATORS[name]()
    return motions.bvh_text(pos[:frames], rot[:frames], ft)


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    """lib/{walk,run}.bvh, lib/more/{wave,jump}.bvh, lib/bad/broken.bvh (line 4 is bad)."""
    root = tmp_path_factory.mktemp("lib")
    (root / "more").mkdir()
    (root / "bad").mkdir()
    for name, where in (("walk", ""), ("run", ""), ("wave", "more"), ("jump", "more")):
        (root / where / f"{name}.bvh").write_text(_clip(name, 12))
    (root / "bad" / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n}\n")
    (root / "notes.txt").write_text("not a clip")
    return root


@pytest.fixture(scope="module")
def client():
    from distributed import Client

    from engine.batch.cluster import local_cluster

    with local_cluster(2) as cluster, Client(cluster) as c:
        c.wait_for_workers(2, timeout=120)
        yield c


def _worker_pids(client) -> dict[str, int]:
    """Each worker's process id, once the scheduler has let go of workers killed by an
    earlier test (until then ``client.run`` can meet an address being removed)."""
    from distributed.comm.core import CommClosedError

    deadline = time.monotonic() + 600  # a restart is slow on a loaded 2-core machine
    while True:
        try:
            client.wait_for_workers(2, timeout=60)
            return client.run(os.getpid)
        except (CommClosedError, OSError, TimeoutError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


def _by_name(results: list[Result], root: Path) -> dict[str, Result]:
    return {Path(r.path).relative_to(root).as_posix(): r for r in results}


# ------------------------------------------------------------ inputs (no cluster)


def test_discover_folders_files_globs_and_what_names_nothing(library, tmp_path, monkeypatch):
    monkeypatch.chdir(library)
    (library / ".hidden.bvh").write_text("x")
    try:
        inputs, problems = discover(["more", "walk.bvh", "*.bvh", "absent.bvh", "no*.obj",
                                     "bad/../more"], "check", out=tmp_path / "out")
    finally:
        (library / ".hidden.bvh").unlink()
    assert [i.path for i in inputs] == [os.path.join("more", "jump.bvh"),
                                        os.path.join("more", "wave.bvh"), "walk.bvh", "run.bvh"]
    assert [i.name for i in inputs] == ["jump.bvh", "wave.bvh", "walk.bvh", "run.bvh"]
    assert inputs[0].output == str(tmp_path / "out" / "jump.check.json")
    assert [p.message for p in problems] == ["absent.bvh: no such file", "no*.obj: no file matches"]


def test_discover_with_a_model_takes_motions_only_and_skips_the_out_dir(library, tmp_path):
    model = library / "more" / "model.obj"
    model.write_text("v 0 0 0\n")
    out = library / "more" / "out"
    out.mkdir()
    (out / "old.bvh").write_text("x")
    try:
        inputs, problems = discover([library / "more"], "render", model=str(model), out=out,
                                    suffix=".png")
    finally:
        model.unlink()
        (out / "old.bvh").unlink()
        out.rmdir()
    assert [i.name for i in inputs] == ["jump.bvh", "wave.bvh"] and not problems
    assert inputs[1].output == str(out / "wave.png")


def test_discover_reports_two_inputs_with_one_output_name(tmp_path):
    (tmp_path / "a.bvh").write_text("x")
    (tmp_path / "a.obj").write_text("x")
    inputs, problems = discover([tmp_path], "check", out=tmp_path / "out")
    assert [i.name for i in inputs] == ["a.bvh"]
    assert len(problems) == 1 and "a.obj" in problems[0].message
    assert "also" in problems[0].message


def test_freshness_is_output_newer_than_every_source(tmp_path):
    src, out = tmp_path / "a.bvh", tmp_path / "a.check.json"
    src.write_text("x")
    assert not is_fresh(str(out), [str(src)])
    out.write_text("{}")
    os.utime(src, ns=(1_000_000_000, 1_000_000_000))
    assert is_fresh(str(out), [str(src), None])
    os.utime(src, None)
    os.utime(out, ns=(1_000_000_000, 1_000_000_000))
    assert not is_fresh(str(out), [str(src)])


def test_outputs_are_written_whole_or_the_input_is_an_error(library, tmp_path):
    target = tmp_path / "deep" / "x.json"
    tasks.write_json(str(target), {"a": 1})
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in (tmp_path / "deep").iterdir()] == ["x.json"]
    clip = str(library / "walk.bvh")
    r = tasks.execute("info", clip, str(tmp_path / "deep"), {})  # a folder is in the way
    assert r["status"] == "error" and r["message"].startswith(f"{clip}: ")
    assert "deep" in r["message"] and [p.name for p in (tmp_path / "deep").iterdir()] == [
        "x.json"]


def test_execute_turns_bad_inputs_into_results_with_their_place(library, tmp_path):
    broken = str(library / "bad" / "broken.bvh")
    r = tasks.execute("info", broken, None, {})
    assert r["status"] == "error"
    assert r["message"].startswith(f"{broken}:{BROKEN_LINE}: ")
    r = tasks.execute("check", str(library / "notes.txt"), None, {})
    assert r["status"] == "error" and "not a scene file (.toml)" in r["message"]
    r = tasks.execute("info", str(tmp_path / "gone.bvh"), None, {})
    assert r["status"] == "error" and r["message"].endswith("gone.bvh: no such file")
    r = tasks.execute(lambda p, o, opts: {"ok": False}, "x", None, {})
    assert r["status"] == "failed"


def test_options_no_input_could_run_with_are_refused_before_any_task(library):
    from engine.formats.errors import GpuskinError

    with pytest.raises(GpuskinError, match="--frames: must be >= 1"):
        Batch("check", [library], frames=0)
    with pytest.raises(GpuskinError, match="unknown option 'size'"):
        Batch("check", [library], size=(10, 10))
    with pytest.raises(GpuskinError, match="--out"):
        Batch("render", [library])
    with pytest.raises(GpuskinError, match="--frames A:B"):
        Batch("bake", [library], out="o")
    with pytest.raises(GpuskinError, match="--ext"):
        Batch("render", [library], out="o", frames=(0, 4), ext=".png")
    with pytest.raises(GpuskinError, match="no such file"):
        Batch("check", [library], model=str(library / "absent.obj"))
    with pytest.raises(GpuskinError, match="notes.txt/out: cannot make the folder"):
        Batch("check", [library], out=library / "notes.txt" / "out")


def test_exit_status_by_the_worst_result():
    ok, failed, error = Result("a", "ok"), Result("b", "failed"), Result("c", "error")
    assert exit_status([ok, ok]) == 0
    assert exit_status([ok, failed]) == 1
    assert exit_status([failed, error, ok]) == 2
    assert exit_status([]) == 0


# ------------------------------------------------------------------ on the cluster


@pytest.mark.gl
def test_one_result_per_input_the_broken_one_with_its_line(library, client):
    results = list(run("check", [library], client, frames=FRAMES))
    got = _by_name(results, library)
    assert sorted(got) == ["bad/broken.bvh", "more/jump.bvh", "more/wave.bvh", "run.bvh",
                           "walk.bvh"]
    broken = got.pop("bad/broken.bvh")
    assert broken.status == "error" and not broken.figures
    assert broken.message.startswith(f"{library / 'bad' / 'broken.bvh'}:{BROKEN_LINE}: ")
    workers = set(client.scheduler_info()["workers"])
    for r in got.values():
        assert r.status == "ok" and r.figures["ok"] is True, r
        assert [f["frames"] for f in r.figures["results"]] == [FRAMES, FRAMES]
        assert r.worker in workers and r.time > 0
    assert exit_status(results) == 2


@pytest.mark.gl
def test_each_worker_makes_its_gl_context_once(library, client):
    def context(path, output, options):
        import os as _os

        from engine.batch import tasks as _tasks

        return {"pid": _os.getpid(), "context": id(_tasks.gl_context()),
                "made": len(_tasks._contexts)}

    results = list(run(context, [library], client))
    results += list(run(context, [library], client))
    by_pid: dict[int, set[int]] = {}
    for r in results:
        by_pid.setdefault(r.figures["pid"], set()).add(r.figures["context"])
        assert r.figures["made"] == 1  # one thread, one context
    assert all(len(ids) == 1 for ids in by_pid.values()), by_pid


@pytest.mark.gl
def test_results_are_those_of_the_subcommand_on_each_input_alone(library, client, capsys,
                                                                 data_dir):
    clips = [library / "walk.bvh", library / "more" / "wave.bvh"]
    checked = _by_name(list(run("check", clips, client, frames=FRAMES)), library)
    summarized = _by_name(list(run("info", clips, client)), library)
    gltf = data_dir / "gltf" / "SimpleSkin.gltf"  # smooth skinning: check's weighted path
    smooth = list(run("check", [gltf], client, frames=FRAMES))
    capsys.readouterr()
    assert main(["check", str(gltf), "--frames", str(FRAMES), "--json"]) == 0
    assert smooth[0].status == "ok" and smooth[0].figures == json.loads(capsys.readouterr().out)
    for clip in clips:
        name = clip.relative_to(library).as_posix()
        assert main(["check", str(clip), "--frames", str(FRAMES), "--json"]) == 0
        assert checked[name].figures == json.loads(capsys.readouterr().out)
        assert main(["info", str(clip), "--json"]) == 0
        assert summarized[name].figures == json.loads(capsys.readouterr().out)


def test_relative_paths_are_the_clients_on_every_worker(library, client, monkeypatch):
    monkeypatch.chdir(library)  # after the workers started elsewhere
    got = {r.path: r for r in run("info", ["walk.bvh", "bad"], client)}
    assert got["walk.bvh"].figures["path"] == "walk.bvh"
    broken = got[os.path.join("bad", "broken.bvh")]
    assert broken.message.startswith(os.path.join("bad", "broken.bvh") + f":{BROKEN_LINE}: ")
    away = tasks.execute("info", "walk.bvh", None, {}, cwd=str(library / "absent"))
    assert away["status"] == "error" and "give absolute paths" in away["message"]


@pytest.mark.gl
def test_with_a_model_every_clip_plays_on_it_as_check_would_alone(library, client, tmp_path,
                                                                  capsys):
    model = tmp_path / "tri.obj"  # one triangle per group, groups named after demo joints
    rows = []
    for k, (group, y) in enumerate((("Hips", 98), ("Spine", 107), ("Head", 150))):  # cm
        rows += [f"g {group}", f"v 0 {y} 0", f"v 10 {y} 0", f"v 0 {y + 10} 5",
                 f"f {3 * k + 1} {3 * k + 2} {3 * k + 3}"]
    model.write_text("\n".join(rows) + "\n")
    results = list(run("check", [library], client, model=str(model), frames=FRAMES))
    assert len(results) == 5  # the model is not an input of its own
    walk = next(r for r in results if r.path.endswith("walk.bvh"))
    assert walk.status == "ok" and walk.figures["vertices"] == 9
    capsys.readouterr()
    assert main(["check", str(model), walk.path, "--frames", str(FRAMES), "--json"]) == 0
    assert walk.figures == json.loads(capsys.readouterr().out)


@pytest.mark.gl
def test_a_killed_worker_loses_nothing_and_an_input_killing_two_is_skipped(tmp_path, client):
    """``crash.bvh`` kills the worker that first runs it (Dask runs it again on
    another); ``poison.bvh`` kills every worker that runs it and is given up after
    two. Every other input still gets its result, once."""
    names = ["walk", "run", "wave", "jump", "idle"]
    for n in names:
        (tmp_path / f"{n}.bvh").write_text(_clip(n, 10))
    (tmp_path / "crash.bvh").write_text(_clip("walk", 10))
    (tmp_path / "poison.bvh").write_text(_clip("run", 10))

    def dies(path, output, options):
        import os as _os
        from pathlib import Path as _Path

        from engine.batch import tasks as _tasks

        marker = _Path(path + ".died")
        if path.endswith("poison.bvh") or (path.endswith("crash.bvh") and not marker.exists()):
            with open(marker, "a") as f:
                f.write(f"{_os.getpid()}\n")
            _os._exit(1)
        return dict(_tasks.check(path, output, options), pid=_os.getpid())

    results = list(run(dies, [tmp_path], client, frames=4))
    got = {Path(r.path).name: r for r in results}
    assert len(results) == len(got) == len(names) + 2
    for n in [*names, "crash"]:
        assert got[f"{n}.bvh"].status == "ok", got[f"{n}.bvh"]
    died = (tmp_path / "crash.bvh.died").read_text().split()
    assert len(died) == 1 and str(got["crash.bvh"].figures["pid"]) != died[0]
    poison = got["poison.bvh"]
    assert poison.status == "error" and poison.message == (
        f"{tmp_path / 'poison.bvh'}: skipped: the worker running it died 2 times")
    assert len((tmp_path / "poison.bvh.died").read_text().split()) == 2
    client.wait_for_workers(2, timeout=120)  # the nannies restart the killed workers


def test_a_worker_killed_from_outside_mid_batch_loses_nothing(tmp_path, client):
    """SIGKILL (the OOM killer's way) to a worker that is running a task."""
    import signal

    for i in range(6):
        (tmp_path / f"c{i}.bvh").write_text("not read")

    def slow(path, output, options):
        import os as _os
        import time as _time

        _time.sleep(0.4)
        return {"pid": _os.getpid()}

    pids = _worker_pids(client)
    killed = None
    results = []
    for r in run(slow, [tmp_path], client):
        results.append(r)
        busy = [w for w, keys in client.processing().items() if keys and w in pids]
        if killed is None and busy:
            killed = pids[busy[0]]
            os.kill(killed, signal.SIGKILL)
    assert killed is not None
    assert sorted(Path(r.path).name for r in results) == [f"c{i}.bvh" for i in range(6)]
    assert all(r.status == "ok" for r in results), results
    client.wait_for_workers(2, timeout=120)


def test_the_local_cluster_takes_only_clients_with_its_certificates(client):
    """Dask's security on the default LocalCluster: TLS only, and only with the
    cluster's own temporary certificates (a local process cannot run code in it)."""
    from distributed import Client
    from distributed.security import Security

    address = client.scheduler.address
    assert address.startswith("tls://127.0.0.1:")
    assert client.submit(lambda x: x + 1, 1).result() == 2
    strangers = [dict(address=address.replace("tls://", "tcp://")),  # plain TCP
                 dict(address=address),  # TLS without certificates
                 dict(address=address, security=Security.temporary())]  # another CA
    for how in strangers:
        with pytest.raises((OSError, TimeoutError, TypeError, ValueError)):
            Client(**how, timeout=3)


@pytest.mark.gl
def test_a_rerun_resumes_an_interrupted_batch(library, client, tmp_path):
    out = tmp_path / "out"
    stream = run("check", [library], client, frames=FRAMES, out=out)
    first = []
    for result in stream:
        first.append(result)
        if sum(r.status == "ok" for r in first) == 2:
            break
    stream.close()  # interrupted: the tasks not started are cancelled
    written = {p for p in out.rglob("*") if p.is_file() and RECORDS not in p.parts}
    assert len(written) >= 2 and not [p for p in written if p.name.startswith(".")]
    assert {Path(record_path(out, str(p))) for p in written} <= set(out.rglob("*.json.json"))

    again = _by_name(list(run("check", [library], client, frames=FRAMES, out=out)), library)
    assert len(again) == 5 and again["bad/broken.bvh"].status == "error"
    skipped = {Path(r.output) for r in again.values() if r.skipped}
    assert skipped == written  # what was done is not done again
    for name, r in again.items():
        if r.status == "ok":
            stored = json.loads(Path(r.output).read_text())
            assert r.figures == stored and stored["ok"] is True
            assert Path(r.output) == out / Path(name).with_suffix(".check.json")
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*.json")
                  if RECORDS not in p.parts) == [
        "more/jump.check.json", "more/wave.check.json", "run.check.json", "walk.check.json"]

    (library / "walk.bvh").touch()  # an edited input is redone
    third = _by_name(list(run("check", [library], client, frames=FRAMES, out=out)), library)
    assert [n for n, r in third.items() if r.status == "ok" and not r.skipped] == ["walk.bvh"]
    forced = list(run("check", [library], client, frames=FRAMES, out=out, force=True))
    assert not any(r.skipped for r in forced)


@pytest.mark.gl
def test_a_rerun_with_other_options_or_another_version_redoes_the_outputs(
        library, client, tmp_path, monkeypatch):
    from PIL import Image

    import engine

    out = tmp_path / "img"
    inputs = [library / "more"]

    def once(**options):
        return {Path(r.path).name: r for r in run("render", inputs, client, out=out,
                                                   samples=0, frame=2, **options)}

    first = once(size=(64, 48))
    assert all(r.ok and not r.skipped for r in first.values())
    same = once(size=(64, 48))
    assert all(r.skipped for r in same.values())
    assert same["wave.bvh"].figures == first["wave.bvh"].figures  # kept in the record
    smaller = once(size=(32, 24))  # "up to date" would keep the 64x48 images
    assert not any(r.skipped for r in smaller.values())
    assert Image.open(out / "wave.png").size == (32, 24)
    record = json.loads(Path(record_path(out, str(out / "wave.png"))).read_text())
    assert record["gpuskin"] == engine.__version__ and record["kind"] == "render"
    assert record["options"]["size"] == [32, 24] and record["options"]["frame"] == 2
    monkeypatch.setattr(engine, "__version__", "0.0.0-other")
    assert not any(r.skipped for r in once(size=(32, 24)).values())
    Path(record_path(out, str(out / "jump.png"))).unlink()  # no record: redone
    monkeypatch.undo()
    again = once(size=(32, 24))
    assert not again["jump.bvh"].skipped and again["wave.bvh"].skipped


@pytest.mark.gl
def test_render_frames_all_and_clamp_fit_each_clip(library, client, tmp_path):
    common = dict(out=tmp_path / "v", size=(32, 24), samples=0, ext=".gif")
    whole = list(run("render", [library / "more" / "wave.bvh"], client, frames="all",
                     **common))
    assert [r.figures["frames"] for r in whole] == [[0, 12]], whole
    short = list(run("render", [library / "more" / "wave.bvh"], client, frames=(5, 100),
                     force=True, **common))
    assert short[0].status == "error" and "beyond the clip, which has 12 frames" in (
        short[0].message or "")
    clamped = list(run("render", [library / "more" / "wave.bvh"], client, frames=(5, 100),
                       clamp=True, **common))
    assert clamped[0].ok and clamped[0].figures["frames"] == [5, 12], clamped


@pytest.mark.gl
def test_render_writes_each_image_under_its_relative_name(library, client, tmp_path):
    from PIL import Image

    out = tmp_path / "img"
    results = list(run("render", [library / "more"], client, out=out, size=(64, 48),
                       samples=0, frame=3))
    assert sorted(Path(r.output).relative_to(out).as_posix() for r in results) == [
        "jump.png", "wave.png"]
    for r in results:
        assert r.status == "ok" and r.figures["frame"] == 3
        image = Image.open(r.output)
        assert image.size == (64, 48)
        pixels = np.asarray(image).reshape(-1, 3)
        assert (pixels != pixels[0]).any()  # something was drawn on the background
    assert sorted(p.name for p in out.iterdir()) == [RECORDS, "jump.png", "wave.png"]
    alone = tmp_path / "alone.png"
    assert main(["render", str(library / "more" / "wave.bvh"), "--frame", "3", "--size",
                 "64x48", "--samples", "0", "-o", str(alone)]) == 0
    np.testing.assert_array_equal(np.asarray(Image.open(out / "wave.png")),
                                  np.asarray(Image.open(alone)))


def test_bake_writes_the_arrays_gpuskin_bake_writes_alone(library, client, data_dir, tmp_path):
    gltf = data_dir / "gltf" / "SimpleSkin.gltf"
    inputs = [library / "walk.bvh", library / "more" / "wave.bvh", gltf]
    out = tmp_path / "baked"
    results = {Path(r.path).name: r for r in
               run("bake", inputs, client, out=out, frames=(0, 6, 2), fps=24.0)}
    assert sorted(p.name for p in out.rglob("*.npz")) == ["SimpleSkin.npz", "walk.npz", "wave.npz"]
    for clip in inputs:
        r = results[clip.name]
        assert r.status == "ok" and r.figures["frames"] == 3, r
        alone = tmp_path / f"alone-{clip.stem}.npz"
        assert main(["bake", str(clip), "--frames", "0:6:2", "--fps", "24", "-o",
                     str(alone)]) == 0
        with np.load(r.output) as batch, np.load(alone) as single:
            assert sorted(batch.files) == sorted(single.files)
            for key in single.files:
                np.testing.assert_array_equal(batch[key], single[key], err_msg=key)


# ------------------------------------------------------------------- the command


@pytest.mark.gl
def test_command_streams_one_json_object_per_input_then_a_table(library, client, capsys):
    import dask

    assert main(["batch", "info", str(library), "--scheduler", client.scheduler.address]
                ) == 2  # no certificate for the TLS scheduler: one line
    assert "a tls:// scheduler needs the client's certificate" in capsys.readouterr().err
    sec = client.security  # the cluster's temporary certificates, given as Dask config
    with dask.config.set({"distributed.comm.require-encryption": True,
                          "distributed.comm.tls.ca-file": sec.tls_ca_file,
                          "distributed.comm.tls.client.cert": sec.tls_client_cert,
                          "distributed.comm.tls.client.key": sec.tls_client_key}):
        code = main(["batch", "check", str(library), "--frames", str(FRAMES), "--json",
                     "--scheduler", client.scheduler.address])
    assert code == 2  # the broken file
    out, err = capsys.readouterr()
    lines = [json.loads(line) for line in out.splitlines()]
    assert len(lines) == 5
    assert {d["status"] for d in lines} == {"ok", "error"}
    assert all(set(d) >= {"path", "status", "figures", "time", "worker"} for d in lines)
    assert "batch check [" in err and "5 inputs: 4 ok, 0 failed, 1 error" in err
    assert f"broken.bvh:{BROKEN_LINE}: " in err  # in the table


@pytest.mark.gl
def test_command_on_its_own_local_cluster_exits_0_when_all_is_ok(library, capsys, tmp_path):
    code = main(["batch", "info", str(library / "more"), "--workers", "1",
                 "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert "local cluster: 1 worker" in err
    assert "2 inputs: 2 ok, 0 failed, 0 error" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == [RECORDS, "jump.info.json",
                                                           "wave.info.json"]
    # a rerun finds every output up to date and starts no cluster
    assert main(["batch", "info", str(library / "more"), "--out", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    assert "local cluster" not in err and out.count("up to date") == 4  # lines + table


def test_command_refuses_what_no_input_could_run_with(library, capsys):
    assert main(["batch", "check", str(library), "--frames", "0"]) == 2
    assert capsys.readouterr().err.strip() == "gpuskin: --frames: must be >= 1, got 0"
    assert main(["batch", "check", str(library), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert main(["batch", "check", str(library), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "cannot connect" in capsys.readouterr().err
