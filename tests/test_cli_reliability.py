"""The gpdm command under bad inputs, interrupts, huge sizes and round trips of its outputs.

Each class of failure is fixed at one place (one rule for outputs, one size bound, one
interrupt policy), and tested here at the command level: the exit status, the one message
line, and the files before and after. `BAD_INPUTS` lists the bad command lines tried.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import gpdm
from gpdm import cli, files
from gpdm.cli import load_file, main
from gpdm.validate import check_size

FRAMES = 40


def _tiny_motion(n_frames: int = FRAMES, fps: float = 120.0):
    """A motion on the hand-written ASF skeleton of tests/data (axis rotations, a dof-less
    joint, 1- and 2-dof joints), which can be written as AMC."""
    data = Path(__file__).parent / "data"
    skeleton = gpdm.mocap.load_asf(data / "tiny.asf")
    first = gpdm.mocap.load_amc(skeleton, data / "tiny.amc")
    t = np.arange(n_frames)[:, None]
    frames = first.frames[0] + 10 * np.sin(0.3 * t + np.arange(first.frames.shape[1]))
    return gpdm.mocap.Motion(frames, first.channels, fps, skeleton)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A walk (BVH, CSV), a tiny-skeleton motion (AMC + ASF) and models of them."""
    folder = tmp_path_factory.mktemp("reliability")
    walk = gpdm.datasets.synthetic_walk(n_frames=FRAMES, fps=60.0, seed=2)
    gpdm.mocap.save_bvh(folder / "walk.bvh", walk)
    Y = gpdm.mocap.PoseEncoder("nips62").fit_transform(walk)
    np.savetxt(folder / "walk.csv", Y, delimiter=",")
    tiny = _tiny_motion()
    gpdm.mocap.save_asf(folder / "tiny.asf", tiny.skeleton)
    gpdm.mocap.save_amc(folder / "tiny.amc", tiny)
    fits = [
        ["walk.bvh", "-o", "w.gpdm"],
        ["walk.bvh", "--subsample", "2", "-o", "w2.gpdm"],
        ["walk.csv", "-o", "c.gpdm"],
        ["tiny.amc", "--asf", "tiny.asf", "--encoding", "all", "--subsample", "4", "-o", "t.gpdm"],
    ]
    for argv in fits:
        argv = [str(folder / a) if "." in a and not a[0].isdigit() else a for a in argv]
        assert main(["fit", *argv, "--max-iter", "4", "--latent-dim", "2"]) == 0
    return folder


def _run(capsys, folder: Path, *argv) -> tuple[int, str, str]:
    status = main([str(a).format(w=folder) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` with its bytes (links as ``->target``)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        if path.is_symlink():
            out[str(path)] = b"->" + os.readlink(path).encode()
        elif path.is_file():
            out[str(path)] = path.read_bytes()
    return out


def _one_line(status: int, err: str) -> str:
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ----------------------------------------------------------------- bad inputs, one table

#: (command line with {w} the work folder, part of the one-line message); every one must exit
#: 2 with that line and leave every file as it was
BAD_INPUTS = [
    # outputs: one rule
    (["fit", "{w}/walk.bvh", "-o", "{w}/walk.bvh"], "unknown model file type '.bvh'"),
    (["fit", "{w}/tiny.amc", "--asf", "{w}/tiny.asf", "-o", "{w}/tiny.asf"], "model file type"),
    (["fit", "{w}/walk.bvh", "-o", "{w}/link.gpdm"], "is also an input"),
    (["fit", "{w}/walk.bvh", "-o", "{w}/nodir/out.gpdm"], "the folder"),
    (["fit", "{w}/walk.bvh", "-o", "{w}/folder.gpdm"], "is a folder"),
    (["fit", "{w}/walk.bvh", "-o", "{w}/readonly.gpdm"], "read-only"),
    (["forecast", "{w}/w.gpdm", "{w}/walk.bvh", "--horizon", "3", "-o", "{w}/walk.bvh"], "input"),
    (["fill", "{w}/w.gpdm", "{w}/walk.csv", "--missing", "3", "-o", "{w}/walk.csv"], "input"),
    (
        [
            "fill",
            "{w}/t.gpdm",
            "{w}/tiny.amc",
            "--asf",
            "{w}/tiny.asf",
            "--missing",
            "3:5",
            "-o",
            "{w}/tiny.amc",
        ],
        "is also an input",
    ),
    (
        [
            "forecast",
            "{w}/t.gpdm",
            "{w}/tiny.amc",
            "--asf",
            "{w}/tiny.asf",
            "--horizon",
            "2",
            "-o",
            "{w}/tiny.bvh",
        ],
        "",  # allowed: tiny.bvh is no input (checked by the test below)
    ),
    (["generate", "{w}/w.gpdm", "--steps", "3", "-o", "{w}/w.gpdm"], "unknown output file"),
    (["generate", "{w}/w.gpdm", "--steps", "3", "-o", "{w}/x.amc"], "is a folder"),  # x.asf
    (["generate", "{w}/w.gpdm", "--steps", "3", "-o", "{w}/folder.bvh"], "is a folder"),
    (["generate", "{w}/w.gpdm", "--steps", "3", "-o", "{w}/nodir/g.csv"], "does not exist"),
    (
        [
            "generate",
            "{w}/w.gpdm",
            "--steps",
            "3",
            "--method",
            "hmc",
            "--samples",
            "2",
            "-o",
            "{w}/h.csv",
        ],
        "h-2.csv: the file exists and is read-only",
    ),
    (["plot", "{w}/w.gpdm", "-o", "{w}/w.gpdm"], "unknown image type"),
    (["plot", "{w}/w.gpdm", "-o", "{w}/folder.png"], "is a folder"),
    (["animate", "{w}/walk.bvh", "-o", "{w}/walk.avi"], "animation file type"),
    (["animate", "{w}/walk.bvh", "-o", "{w}/readonly.gif"], "read-only"),
    # sizes: one bound
    (["generate", "{w}/w.gpdm", "--steps", "10000000000", "-o", "{w}/g.bvh"], "--steps 1000"),
    (["generate", "{w}/w.gpdm", "--steps", "10000000000", "-o", "{w}/g.npy"], "free in its"),
    (
        ["generate", "{w}/w.gpdm", "--steps", "100000", "--method", "hmc", "-o", "{w}/g.csv"],
        "--steps: 100000 would need about",
    ),
    (
        ["generate", "{w}/w.gpdm", "--steps", "1000000", "--method", "optimize", "-o", "{w}/g.npy"],
        "--steps: 1000000 would need about",
    ),
    (
        ["forecast", "{w}/w.gpdm", "{w}/walk.bvh", "--horizon", "100000000000", "-o", "{w}/f.npy"],
        "--horizon 100000000000",
    ),
    (
        ["forecast", "{w}/w.gpdm", "{w}/walk.bvh", "--horizon", "1e11", "-o", "{w}/f.npy"],
        "--horizon: expected an integer >= 1",
    ),
    (["plot", "{w}/w.gpdm", "--steps", "10000000000", "-o", "{w}/p.png"], "--steps: 1000"),
    (["plot", "{w}/w.gpdm", "--steps", "1e10", "-o", "{w}/p.png"], "--steps: expected an"),
    (["plot", "{w}/w.gpdm", "--width", "100000", "--height", "100000", "-o", "{w}/p.png"], "--w"),
    # ranges
    (
        ["fill", "{w}/w.gpdm", "{w}/walk.bvh", "--missing", "0:99999999999", "-o", "{w}/f.bvh"],
        "end",
    ),
    (["fit", "{w}/walk.bvh", "--missing", "0:20000000", "-o", "{w}/m.gpdm"], "past the end"),
    (["fit", "{w}/walk.bvh", "--missing", "99999999999", "-o", "{w}/m.gpdm"], "past the end"),
    (["fill", "{w}/w.gpdm", "{w}/walk.bvh", "--missing", "5:3", "-o", "{w}/f.bvh"], "ranges"),
    (["fill", "{w}/w.gpdm", "{w}/walk.bvh", "--missing", "-1", "-o", "{w}/f.bvh"], "ranges"),
    (["fill", "{w}/w.gpdm", "{w}/walk.bvh", "--missing", "3,,4", "-o", "{w}/f.bvh"], "ranges"),
    # options that raised tracebacks or were ignored
    (["plot", "{w}/w.gpdm", "--dpi", "0", "-o", "{w}/p.png"], "--dpi: expected an integer >= 1"),
    (["plot", "{w}/w.gpdm", "--width", "0", "-o", "{w}/p.png"], "--width: expected an integer"),
    (["plot", "{w}/w.gpdm", "--height", "-3", "-o", "{w}/p.png"], "--height: expected an"),
    (["plot", "{w}/w.gpdm", "--steps", "-5", "-o", "{w}/p.png"], "--steps: expected an integer"),
    (["generate", "{w}/w.gpdm", "--steps", "-5", "-o", "{w}/g.bvh"], "--steps: expected an"),
    (["generate", "{w}/w.gpdm", "--steps", "3", "--samples", "1", "-o", "{w}/g.bvh"], "--samp"),
    (["fit", "{w}/walk.bvh", "--bounds", "1e-300:1e-299", "-o", "{w}/b.gpdm"], "1e-100 <= LOW"),
    (["fit", "{w}/walk.bvh", "--bounds", "1:1e309", "-o", "{w}/b.gpdm"], "LOW < HIGH <= 1e+100"),
    (["fit", "{w}/walk.bvh", "--bounds", "nan:1", "-o", "{w}/b.gpdm"], "expected LOW:HIGH"),
    # messages in the user's terms
    (["fit", "{w}/rank2.csv", "--latent-dim", "61", "-o", "{w}/l.gpdm"], "use latent_dim <= 1"),
    (["fit", "{w}/huge.amc", "--asf", "{w}/tiny.asf", "-o", "{w}/l.gpdm"], "frame 3 (0-based)"),
    (["fit", "{w}/huge.csv", "-o", "{w}/l.gpdm"], "frame 1 (0-based), column 2 is 1e+300"),
    (
        [
            "forecast",
            "{w}/w.gpdm",
            "{w}/tiny.amc",
            "--asf",
            "{w}/tiny.asf",
            "--horizon",
            "2",
            "-o",
            "{w}/f.bvh",
        ],
        "of the model's channels are missing",
    ),
    (["fill", "{w}/w2.gpdm", "{w}/walk45.bvh", "--missing", "3", "-o", "{w}/f.bvh"], "45 Hz"),
]


def _bad_input_files(folder: Path) -> None:
    """The files the bad inputs refer to: links, folders, read-only files, huge values."""
    for name in ("folder.gpdm", "folder.bvh", "folder.png", "x.asf"):
        (folder / name).mkdir(exist_ok=True)
    if not (folder / "link.gpdm").is_symlink():
        (folder / "link.gpdm").symlink_to(folder / "walk.bvh")
    for name in ("readonly.gpdm", "readonly.gif", "h-2.csv"):
        (folder / name).write_text("keep me\n")
        (folder / name).chmod(0o444)
    text = (folder / "tiny.amc").read_text().splitlines()
    frame = text.index("4")  # the fourth frame (0-based 3): its first bone line gets 1e300
    bone, *values = text[frame + 1].split()
    text[frame + 1] = " ".join([bone, "1e300", *values[1:]])
    (folder / "huge.amc").write_text("\n".join(text) + "\n")
    (folder / "huge.csv").write_text("1,2,3\n4,5,1e300\n7,8,9\n")
    rank2 = np.random.default_rng(0).standard_normal((100, 2)) @ np.ones((2, 62))
    np.savetxt(folder / "rank2.csv", rank2 + np.arange(62), delimiter=",")
    walk = gpdm.mocap.load_bvh(folder / "walk.bvh")
    gpdm.mocap.save_bvh(folder / "walk45.bvh", dataclasses.replace(walk, fps=45.0))


@pytest.mark.parametrize(("argv", "message"), BAD_INPUTS, ids=range(len(BAD_INPUTS)))
def test_bad_inputs_exit_2_with_one_line_and_touch_nothing(work, capsys, argv, message):
    _bad_input_files(work)
    before = _snapshot(work)
    status, _, err = _run(capsys, work, *argv)
    if not message:  # the control case: the command succeeds
        assert status == 0, err
        return
    assert message in _one_line(status, err)
    assert ".tmp" not in err
    assert _snapshot(work) == before


def test_the_count_of_bad_inputs():
    """The report counts these: every one is handled (the test above)."""
    assert sum(1 for _, message in BAD_INPUTS if message) == len(BAD_INPUTS) - 1 == 47


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_folder_is_refused_before_the_work(work, capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        status, _, err = _run(capsys, work, "fit", "{w}/walk.bvh", "-o", locked / "m.gpdm")
        line = _one_line(status, err)
        assert f"{locked / 'm.gpdm'}: cannot write in the folder" in line
        assert "objective" not in err and list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


def test_a_symbolic_link_output_is_written_through(work, capsys, tmp_path):
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    status, _, err = _run(capsys, work, "generate", "{w}/w.gpdm", "--steps", "3", "-o", link)
    assert status == 0, err
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert len(real.read_text().splitlines()) == 4  # header and 3 frames
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "real.csv"]


# ----------------------------------------------------------------- several outputs


def test_one_failing_output_replaces_none(work, monkeypatch, tmp_path):
    """All outputs go to temporary files first: a failure in the second leaves the first."""
    first, second = tmp_path / "a.csv", tmp_path / "b.csv"
    first.write_text("old a\n")

    def failing():
        yield np.zeros((2, 3))
        raise OSError("disk full")

    outputs = [files.Output(first, 2, [np.ones((2, 3))]), files.Output(second, 2, failing())]
    with pytest.raises(OSError, match="disk full"):
        files.write_outputs(outputs, None)
    assert first.read_text() == "old a\n" and sorted(tmp_path.iterdir()) == [first]


def test_amc_and_its_asf_are_replaced_together(work, capsys, tmp_path):
    out = tmp_path / "g.amc"
    status, out_text, err = _run(capsys, work, "generate", "{w}/t.gpdm", "--steps", "5", "-o", out)
    assert status == 0, err
    assert f"wrote {out}, {tmp_path / 'g.asf'}: 5 generated frames" in out_text


# ----------------------------------------------------------------- sizes


@pytest.mark.parametrize(
    "call",
    [
        lambda m: m.simulate(m.X_[0][-1], 10**10),
        lambda m: m.reconstruct(np.zeros((200_000, 2))),
        lambda m: m.sample(m.X_[0][-1], 100_000, 2),
        lambda m: m.optimize_trajectory(x_start=m.X_[0][-1], n_steps=10**7),
        lambda m: m.forecast(m.Y_[0] + m.mean_, 10**12),
        lambda m: m.forecast(m.Y_[0] + m.mean_, 2000, optimize=True),
        lambda m: m.forecast(np.tile(m.Y_[0] + m.mean_, (50, 1)), 1),
    ],
    ids=[
        "simulate",
        "reconstruct",
        "sample",
        "optimize_trajectory",
        "forecast",
        "forecast-optimized",
        "forecast-long-observed",
    ],
)
def test_library_sizes_are_checked_before_any_allocation(work, monkeypatch, call):
    monkeypatch.setenv("GPDM_MEMORY_LIMIT", str(10**8))
    model = load_file(work / "w.gpdm").model
    with pytest.raises(gpdm.InputError, match=r"would need about .* of memory, more than gpdm's"):
        call(model)


def test_check_size_names_the_size():
    assert check_size(10, 8, "n", limit=80) == 10
    with pytest.raises(gpdm.InputError, match=r"^--steps: 11 would need about 88 bytes"):
        check_size(11, 8, "--steps", limit=80)


@pytest.mark.parametrize("suffix", [".bvh", ".csv", ".npy", ".amc"])
def test_chunked_generation_equals_one_shot(work, capsys, monkeypatch, tmp_path, suffix):
    model = "t" if suffix == ".amc" else "w"
    one = tmp_path / f"one{suffix}"
    assert _run(capsys, work, "generate", f"{{w}}/{model}.gpdm", "--steps", "11", "-o", one)[0] == 0
    monkeypatch.setattr(cli, "CHUNK_STEPS", 4)
    many = tmp_path / f"many{suffix}"
    assert (
        _run(capsys, work, "generate", f"{{w}}/{model}.gpdm", "--steps", "11", "-o", many)[0] == 0
    )
    one, many = (files.read_input(p, tmp_path / "one.asf") for p in (one, many))
    if one.motion is None:
        np.testing.assert_allclose(one.Y, many.Y, rtol=1e-9, atol=1e-9)
        assert len(many.Y) == 11
    else:
        assert (one.motion.fps, one.motion.channels) == (many.motion.fps, many.motion.channels)
        np.testing.assert_allclose(one.motion.frames, many.motion.frames, rtol=1e-9, atol=1e-9)
        assert len(many.motion) == 11


# ----------------------------------------------------------------- rates and round trips


def test_fill_answers_at_the_input_rate(work, capsys):
    """A model learned at --subsample 2 fills a 60 Hz walk at 60 Hz, frame numbers of the file."""
    status, out, err = _run(
        capsys,
        work,
        "fill",
        "{w}/w2.gpdm",
        "{w}/walk.bvh",
        "--missing",
        "10:20",
        "-o",
        "{w}/f2.bvh",
    )
    assert status == 0, err
    assert f"10 of {FRAMES} frames filled in (5 at the model's rate" in out
    walk, filled = (gpdm.mocap.load_bvh(work / n) for n in ("walk.bvh", "f2.bvh"))
    assert len(filled) == FRAMES and filled.fps == 60.0
    changed = np.flatnonzero(np.abs(filled.frames - walk.frames).max(axis=1) > 1e-6)
    assert set(changed) <= set(range(10, 20)) and len(changed) > 5


def test_forecast_answers_at_the_input_rate(work, capsys):
    status, _, err = _run(
        capsys,
        work,
        "forecast",
        "{w}/w2.gpdm",
        "{w}/walk.bvh",
        "--horizon",
        "5",
        "--with-observed",
        "-o",
        "{w}/f2.bvh",
    )
    assert status == 0, err
    motion = gpdm.mocap.load_bvh(work / "f2.bvh")
    assert len(motion) == FRAMES + 5 and motion.fps == 60.0
    walk = gpdm.mocap.load_bvh(work / "walk.bvh")
    np.testing.assert_allclose(motion.frames[:FRAMES], walk.frames, atol=1e-6)


def test_amc_output_keeps_its_rate(work, capsys, tmp_path):
    out = tmp_path / "g.amc"
    assert _run(capsys, work, "generate", "{w}/t.gpdm", "--steps", "6", "-o", out)[0] == 0
    assert out.read_text().splitlines()[0].endswith(", fps: 30.0")
    assert gpdm.mocap.load_amc(tmp_path / "g.asf", out).fps == 30.0


@pytest.mark.parametrize("suffix", [".bvh", ".csv", ".npy", ".amc"])
def test_every_generated_type_reads_back_in_every_motion_command(work, capsys, tmp_path, suffix):
    """What ``gpdm generate`` writes, ``fit``, ``forecast``, ``fill`` and ``animate`` read."""
    model = work / ("t.gpdm" if suffix == ".amc" else "w.gpdm")
    out = tmp_path / f"g{suffix}"
    assert _run(capsys, work, "generate", model, "--steps", "12", "-o", out)[0] == 0
    asf = ["--asf", tmp_path / "g.asf"] if suffix == ".amc" else []
    encoding = ["--encoding", "all"] if suffix == ".amc" else []
    commands = [
        [
            "fit",
            out,
            *asf,
            *encoding,
            "--max-iter",
            "2",
            "--latent-dim",
            "2",
            "-o",
            tmp_path / "r.gpdm",
        ],
        ["forecast", model, out, *asf, "--horizon", "3", "-o", tmp_path / "f.csv"],
        ["fill", model, out, *asf, "--missing", "4:6", "-o", tmp_path / "l.csv"],
        ["animate", out, *asf, "--model", model, "-o", tmp_path / "a.gif"],
    ]
    for argv in commands:
        status, _, err = _run(capsys, work, *argv)
        assert status == 0, (argv[0], err)
    # the generated motion is at the model's rate, so nothing is subsampled again
    assert len(np.loadtxt(tmp_path / "l.csv", delimiter=",", skiprows=1)) == 12
    if suffix in (".bvh", ".amc"):
        rate = 30.0 if suffix == ".amc" else 60.0
        assert load_file(tmp_path / "r.gpdm").metadata["encoder"]["fps"] == rate


def test_a_bvh_written_from_an_amc_model_is_read_on_the_model_skeleton(work, capsys, tmp_path):
    """The BVH that ``generate`` writes from an AMC-trained model (axis rotations, a dof-less
    joint: its skeleton is the BVH form of the model's) gives the answers its AMC twin gives."""
    model = work / "t.gpdm"
    for suffix in (".bvh", ".amc"):
        out = tmp_path / f"g{suffix}"
        assert _run(capsys, work, "generate", model, "--steps", "12", "-o", out)[0] == 0
    asf = ["--asf", tmp_path / "g.asf"]
    for name, asks in (("forecast", ["--horizon", "3"]), ("fill", ["--missing", "4:6"])):
        for suffix, extra in ((".bvh", []), (".amc", asf)):
            argv = [name, model, tmp_path / f"g{suffix}", *extra, *asks]
            status, _, err = _run(capsys, work, *argv, "-o", tmp_path / f"{name}{suffix}.csv")
            assert status == 0, (name, suffix, err)
        bvh, amc = (
            np.loadtxt(tmp_path / f"{name}{s}.csv", delimiter=",", skiprows=1)
            for s in (".bvh", ".amc")
        )
        np.testing.assert_allclose(bvh, amc, rtol=0, atol=1e-4 * np.abs(amc).max())


# ----------------------------------------------------------------- interrupts


def _command(folder: Path, *argv) -> subprocess.Popen:
    env = dict(os.environ, GPDM_BLAS_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "gpdm.cli", *map(str, argv)],
        cwd=folder,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(".") and ".tmp" in p.name]


@pytest.mark.parametrize(
    ("signum", "delay", "status"),
    [(signal.SIGINT, 0.5, 130), (signal.SIGTERM, 1.5, 143), (signal.SIGINT, "fitting", 130)],
    ids=["sigint-while-starting", "sigterm-while-starting", "sigint-while-fitting"],
)
def test_an_interrupted_fit_keeps_the_old_output(work, tmp_path, signum, delay, status):
    (tmp_path / "walk.bvh").write_bytes((work / "walk.bvh").read_bytes())
    (tmp_path / "out.gpdm").write_text("old model\n")
    # the progress bar prints a line at each tenth: after 500 iterations, while the fit runs
    # (MAP: it runs to max_iter; the default converges in a few hundred iterations)
    process = _command(
        tmp_path, "fit", "walk.bvh", "--learning", "map", "--max-iter", "5000", "-o", "out.gpdm"
    )
    if delay == "fitting":
        assert "500/5000" in process.stderr.readline()
    else:
        time.sleep(delay)
    process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    assert process.returncode == status, err
    assert "interrupted" in err.splitlines()[-1] and "Traceback" not in err
    assert (tmp_path / "out.gpdm").read_text() == "old model\n"
    assert _temporaries(tmp_path) == []


def test_sigterm_during_a_long_generate_removes_its_temporary_file(work, tmp_path):
    (tmp_path / "w.gpdm").write_bytes((work / "w.gpdm").read_bytes())
    (tmp_path / "g.bvh").write_text("old motion\n")
    process = _command(tmp_path, "generate", "w.gpdm", "--steps", "5000000", "-o", "g.bvh")
    deadline = time.monotonic() + 60
    while not _temporaries(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _temporaries(tmp_path), "the write never started"
    time.sleep(0.5)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143, err
    assert (tmp_path / "g.bvh").read_text() == "old motion\n"
    assert _temporaries(tmp_path) == []
