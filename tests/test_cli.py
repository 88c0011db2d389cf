"""The gpdm command end to end through ``main(argv)`` on small data."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
from PIL import Image

import gpdm
from gpdm import progress, report, scores
from gpdm.cli import load_file, main
from gpdm.progress import ProgressBar
from gpdm.report import snr_and_length_scales

FRAMES = 30


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder with a walk as BVH, ASF+AMC, CSV (with header) and NPY, and a model of it."""
    folder = tmp_path_factory.mktemp("cli")
    walk = gpdm.datasets.synthetic_walk(n_frames=FRAMES, fps=60.0, seed=2)
    gpdm.mocap.save_bvh(folder / "walk.bvh", walk)
    gpdm.mocap.save_asf(folder / "walk.asf", walk.skeleton)
    gpdm.mocap.save_amc(folder / "walk.amc", walk)
    encoder = gpdm.mocap.PoseEncoder("nips62")
    Y = encoder.fit_transform(walk)
    np.save(folder / "walk.npy", Y)
    lines = [",".join(encoder.channels_)] + [",".join(repr(float(v)) for v in row) for row in Y]
    (folder / "walk.csv").write_text("\n".join(lines) + "\n")
    status = main(
        ["fit", str(folder / "walk.bvh"), "--max-iter", "8", "-o", str(folder / "w.gpdm")]
    )
    assert status == 0
    amc = [str(folder / "walk.amc"), "--asf", str(folder / "walk.asf"), "--max-iter", "3"]
    assert main(["fit", *amc, "-o", str(folder / "amc.gpdm")]) == 0
    return folder


def _run(capsys, *argv) -> tuple[int, str, str]:
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def _one_line_error(status: int, err: str) -> str:
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# ----------------------------------------------------------------- fit and info


def test_fit_writes_a_model_that_reproduces_its_objective(work, capsys):
    status, out, err = _run(
        capsys, "fit", work / "walk.bvh", "--max-iter", "8", "--seed", "3", "-o", work / "a.gpdm"
    )
    assert status == 0
    assert "fitted a 3-D GPDM (linear+rbf dynamics, order 1) to 1 sequence(s) of 30 frames" in out
    assert "8 iterations" in out and "wrote" in out
    assert "objective" in err and "8/8" in err  # the progress bar
    saved = load_file(work / "a.gpdm")
    assert saved.model.n_iter_ == 8
    assert saved.encoder.preset == "nips62"
    assert f"-> {saved.model.neg_log_posterior():.2f}" in out


def test_fit_settings_from_options(work, capsys):
    status, out, _ = _run(
        capsys,
        "fit",
        work / "walk.amc",
        "--asf",
        work / "walk.asf",
        "--subsample",
        "2",
        "--encoding",
        "wang50",
        "--latent-dim",
        "2",
        "--dynamics",
        "rbf",
        "--order",
        "2",
        "--velocity",
        "--balance",
        "auto",
        "--max-iter",
        "3",
        "-o",
        work / "b.gpdm",
    )
    assert status == 0, out
    m = load_file(work / "b.gpdm")
    model = m.model
    assert (model.latent_dim, model.dynamics, model.order, model.velocity) == (2, "rbf", 2, True)
    assert model.balance == "auto" and m.encoder.preset == "wang50"
    assert [len(x) for x in model.X_] == [FRAMES // 2]
    assert m.metadata["extra"]["subsample"] == 2


def test_fit_back_constraint_from_options(work, capsys):
    for choice, shown in (("none", False), (None, True)):
        out_file = work / f"bc-{choice}.gpdm"
        options = ["--max-iter", "3"] + ([] if choice is None else ["--back-constraint", choice])
        status, out, _ = _run(capsys, "fit", work / "walk.bvh", *options, "-o", out_file)
        assert status == 0, out
        model = load_file(out_file).model
        assert model.state_.settings.latent_constraint == ("linear" if shown else "none")
        status, out, _ = _run(capsys, "info", out_file)
        assert ("observed latents linear in the poses" in out) == shown


def test_fit_constant_channels_from_options(work, capsys):
    """A constant channel is left out of the map term by default (well_posed) and shown by
    ``gpdm info``; ``--constant-channels keep`` counts it, and the file stores the choice."""
    Y = np.load(work / "walk.npy")
    np.save(work / "flat.npy", np.insert(Y, 2, 7.0, axis=1))
    for choice, left_out in ((None, True), ("keep", False)):
        out_file = work / f"cc-{choice}.gpdm"
        options = ["--max-iter", "3"] + ([] if choice is None else ["--constant-channels", choice])
        status, out, _ = _run(capsys, "fit", work / "flat.npy", *options, "-o", out_file)
        assert status == 0, out
        model = load_file(out_file).model
        assert model.constant_channels == choice
        assert model.state_.structure.channels == (
            None if not left_out else tuple(k for k in range(Y.shape[1] + 1) if k != 2)
        )
        status, out, _ = _run(capsys, "info", out_file)
        assert ("constant channels [2] left out of the map term" in out) == left_out
        assert f"constant_channels={choice!r}" in out


def test_fit_well_posed_floors_from_options(work, capsys):
    out_file = work / "floors.gpdm"
    options = ["--dynamics-floor", "0.2", "--map-floor", "0.05", "--max-iter", "3"]
    status, out, _ = _run(capsys, "fit", work / "walk.bvh", *options, "-o", out_file)
    assert status == 0, out
    model = load_file(out_file).model
    assert model.state_.settings.method == "well_posed"
    assert (model.dynamics_floor, model.map_floor) == (0.2, 0.05)
    status, out, _ = _run(capsys, "info", out_file)
    assert "learning: well_posed" in out
    assert "dynamics floor 0.2 of a latent step" in out and "map floor 0.05" in out


def test_fit_with_rotvec_root_rotation(work, capsys):
    options = ("--root-rotation", "rotvec", "--max-iter", "3", "-o", work / "r.gpdm")
    status, out, _ = _run(capsys, "fit", work / "walk.bvh", *options)
    assert status == 0, out
    saved = load_file(work / "r.gpdm")
    encoder = saved.encoder
    assert (
        encoder.root_rotation == "rotvec"
        and saved.metadata["format_version"] == gpdm.io.FORMAT_VERSION
    )
    Y = encoder.transform(gpdm.mocap.load_bvh(work / "walk.bvh"))
    np.testing.assert_allclose(saved.model.Y_[0] + saved.model.mean_, Y, rtol=0, atol=1e-12)
    euler = gpdm.mocap.PoseEncoder("nips62").fit_transform(gpdm.mocap.load_bvh(work / "walk.bvh"))
    assert not np.allclose(Y[:, encoder.rotation_columns_], euler[:, encoder.rotation_columns_])


def test_fit_reads_a_folder_or_a_pattern_of_motions(work, capsys, tmp_path):
    """A folder of AMC files with its one ASF, or a pattern: every file is a sequence."""
    walk = gpdm.mocap.load_amc(work / "walk.asf", work / "walk.amc")
    folder = tmp_path / "walks"
    folder.mkdir()
    gpdm.mocap.save_asf(folder / "walker.asf", walk.skeleton)
    for k, (a, b) in enumerate([(0, 20), (5, 30)]):
        gpdm.mocap.save_amc(folder / f"w{k}.amc", walk[a:b])
    (folder / "notes.txt").write_text("not a motion")
    options = ("--max-iter", "2", "--latent-dim", "2")
    status, _, err = _run(capsys, "fit", folder, *options, "-o", tmp_path / "f.gpdm")
    assert status == 0, err
    assert [len(x) for x in load_file(tmp_path / "f.gpdm").model.X_] == [20, 25]
    pattern = str(folder / "w*.amc")
    status, _, err = _run(capsys, "fit", pattern, *options, "-o", tmp_path / "g.gpdm")
    assert status == 0, err
    assert [len(x) for x in load_file(tmp_path / "g.gpdm").model.X_] == [20, 25]
    status, _, err = _run(capsys, "fit", str(folder / "z*.bvh"), "-o", tmp_path / "h.gpdm")
    assert "z*.bvh: no motion file (.amc .bvh .csv .npy) matches it" in _one_line_error(status, err)
    empty = tmp_path / "empty"
    empty.mkdir()
    status, _, err = _run(capsys, "fit", empty, "-o", tmp_path / "h.gpdm")
    assert "a folder without motion files" in _one_line_error(status, err)


def test_fit_several_pose_matrices_with_a_header(work, capsys):
    status, out, _ = _run(
        capsys,
        "fit",
        work / "walk.csv",
        work / "walk.csv",
        "--dynamics",
        "none",
        "--max-iter",
        "3",
        "-o",
        work / "c.gpdm",
    )
    assert status == 0 and "2 sequence(s) of 30+30 frames x 62 channels" in out
    saved = load_file(work / "c.gpdm")
    assert saved.encoder is None and saved.channels[0] == "root.tx"
    assert saved.model.dynamics is None
    Y = np.load(work / "walk.npy")
    np.testing.assert_allclose(saved.model.Y_[0] + saved.model.mean_, Y, atol=1e-12)


def test_info_reports_hyperparameters_snr_and_length_scales(work, capsys):
    status, out, _ = _run(capsys, "info", work / "w.gpdm")
    assert status == 0
    model = load_file(work / "w.gpdm").model
    a, b = model.alpha_, model.beta_
    assert "1 sequence(s) of 30 frames, D = 62 channels" in out
    assert (
        "encoding 'nips62' at 60 Hz, root rotation 'euler'" in out
        and "latent dimension d = 3" in out
    )
    assert "alpha2 = " in out and "(rbf inverse width)" in out and "(noise precision)" in out
    assert f"SNR = sqrt(beta1 beta3) = {np.sqrt(b[0] * b[2]):.4g}" in out
    assert f"length scale 1/sqrt(beta2) = {1 / np.sqrt(b[1]):.4g}" in out
    assert f"SNR = sqrt(alpha1 alpha4) = {np.sqrt(a[0] * a[3]):.4g}" in out
    assert f"= {model.neg_log_posterior():.6f}" in out
    assert "fit: 8 iterations" in out


def test_snr_and_length_scales_follow_the_kernel_names():
    names = ("rbf scale", "rbf inverse width (x_t)", "rbf inverse width (x_t-1)", "noise precision")
    snr, scales = snr_and_length_scales(names, np.array([2.0, 4.0, 16.0, 8.0]))
    assert snr == 4.0 and scales == [0.5, 0.25]
    snr, scales = snr_and_length_scales(("linear scale", "noise precision"), np.array([3.0, 12.0]))
    assert snr == 6.0 and scales == []


# ----------------------------------------------------------------- plot and animate


@pytest.mark.parametrize("kind", ["latent", "variance", "history", "poses"])
def test_plot_writes_a_png_of_the_requested_size(work, capsys, kind):
    path = work / f"{kind}.png"
    status, out, _ = _run(
        capsys,
        "plot",
        work / "w.gpdm",
        "--kind",
        kind,
        "--width",
        "320",
        "--height",
        "240",
        "-o",
        path,
    )
    assert status == 0 and f"{kind} plot" in out
    with Image.open(path) as image:
        assert image.format == "PNG" and image.size == (320, 240)
        pixels = np.asarray(image.convert("L"))
    assert (pixels < 128).mean() > 0.002  # not blank


def test_animate_motions_side_by_side(work, capsys):
    path = work / "both.gif"
    status, out, _ = _run(
        capsys,
        "animate",
        work / "walk.bvh",
        work / "walk.amc",
        "--asf",
        work / "walk.asf",
        "--fps",
        "20",
        "-o",
        path,
    )
    assert status == 0 and "2 motion(s) side by side" in out
    with Image.open(path) as image:
        assert image.n_frames == FRAMES // 3
        assert image.size == (2 * 240, 272)


def test_animate_pose_matrix_through_a_model(work, capsys):
    path = work / "poses.gif"
    status, _, err = _run(
        capsys, "animate", work / "walk.npy", "--model", work / "w.gpdm", "-o", path
    )
    assert status == 0, err
    with Image.open(path) as image:
        assert image.n_frames == FRAMES // 2
    status, _, err = _run(capsys, "animate", work / "walk.npy", "-o", work / "x.gif")
    assert "a pose matrix has no skeleton; pass --model" in _one_line_error(status, err)


# ----------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["fit", "{w}/absent.bvh", "-o", "{w}/x.gpdm"], "absent.bvh: no such file"),
        (["fit", "{w}/walk.txt", "-o", "{w}/x.gpdm"], "unknown motion file type '.txt'"),
        (["fit", "{w}/walk.amc", "-o", "{w}/x.gpdm"], "needs its skeleton; pass --asf"),
        (["fit", "{w}/walk.bvh", "--order", "3", "-o", "{w}/x.gpdm"], "invalid choice: 3"),
        (
            ["fit", "{w}/walk.bvh", "--root-rotation", "quat", "-o", "{w}/x.gpdm"],
            "argument --root-rotation: invalid choice: 'quat'",
        ),
        (["fit", "{w}/walk.bvh", "--balance", "-1", "-o", "{w}/x.gpdm"], "'auto' or a positive"),
        (["fit", "{w}/walk.bvh", "--map-floor", "0", "-o", "{w}/x.gpdm"], "a positive number"),
        (
            [
                "fit",
                "{w}/walk.bvh",
                "--learning",
                "map",
                "--dynamics-floor",
                "0.2",
                "-o",
                "{w}/x.gpdm",
            ],
            "belong to learning='well_posed', not 'map'",
        ),
        (["fit", "{w}/walk.bvh", "--latent-dim", "70", "-o", "{w}/x.gpdm"], "latent_dim"),
        (["fit", "{w}/walk.bvh", "{w}/walk.csv", "-o", "{w}/x.gpdm"], "got a mix"),
        (["fit", "{w}/walk.bvh", "--missing", "40:x", "-o", "{w}/x.gpdm"], "frame ranges"),
        (["fit", "{w}/walk.bvh", "--missing", "3@1:2", "-o", "{w}/x.gpdm"], "motion number 1..1"),
        (["fit", "{w}/walk.bvh"], "the following arguments are required: -o/--output"),
        (["info", "{w}/walk.bvh"], "expected a gpdm model file"),
        (["info", "{w}/corrupt.gpdm"], "may be truncated"),
        (["info", "{w}/absent.gpdm"], "no such model file"),
        (["plot", "{w}/w.gpdm", "-o", "{w}/p.jpeg"], "unknown image type '.jpeg'"),
        (["plot", "{w}/c.gpdm", "--kind", "poses", "-o", "{w}/p.png"], "trained on motion files"),
        (["generate", "{w}/w.gpdm", "--steps", "5", "-o", "{w}/g.xyz"], "unknown output file"),
        (
            ["generate", "{w}/w.gpdm", "--steps", "5", "-o", "{w}/g.amc"],
            "Save this skeleton as BVH",
        ),
        (["animate", "{w}/walk.bvh", "-o", "{w}/a.avi"], "animation file type '.avi'"),
        (["demo", "--amc", "{w}/walk.amc"], "--amc and --asf go together"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)
def test_user_errors_exit_2_with_one_line(work, capsys, argv, message):
    (work / "walk.txt").write_text("1 2 3\n")
    (work / "corrupt.gpdm").write_bytes((work / "w.gpdm").read_bytes()[:300])
    if not (work / "c.gpdm").exists():
        main(["fit", str(work / "walk.csv"), "--max-iter", "2", "-o", str(work / "c.gpdm")])
        capsys.readouterr()
    status, _, err = _run(capsys, *(a.format(w=work) for a in argv))
    assert message in _one_line_error(status, err)
    assert not (work / "x.gpdm").exists()


def test_help_lists_commands_and_examples(capsys):
    status, out, _ = _run(capsys, "--help")
    assert status == 0
    for command in ("fit", "generate", "forecast", "fill", "plot", "animate", "info", "demo"):
        assert command in out
    for command in ("fit", "generate", "forecast", "fill", "plot", "animate", "info", "demo"):
        status, out, _ = _run(capsys, command, "--help")
        assert status == 0 and "example" in out, command


def test_interrupt_exits_130_without_output(work, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gpdm.GPDM, "fit", interrupted)
    status, _, err = _run(capsys, "fit", work / "walk.bvh", "-o", work / "i.gpdm")
    assert status == 130 and "interrupted" in err and "Traceback" not in err
    assert not (work / "i.gpdm").exists()


# ----------------------------------------------------------------- progress bar


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_on_a_terminal_rewrites_one_line():
    stream = _Terminal()
    bar = ProgressBar(4, "fit", stream=stream)
    for i, value in enumerate([9.0, 7.0, 5.0, 3.5], start=1):
        bar(i, value)
    bar.close()
    text = stream.getvalue()
    assert text.startswith("\rfit [") and text.endswith("\n")
    assert "4/4  objective 3.5000" in text and "[########################]" in text
    assert text.count("\n") == 1


def test_progress_bar_in_a_log_prints_tenths():
    stream = io.StringIO()
    bar = ProgressBar(100, "fit", stream=stream)
    for i in range(1, 101):
        bar(i, float(-i))
    bar.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 10 and "100/100  objective -100.0000" in lines[-1]
    assert "left" in lines[0] and "left" not in lines[-1]


def test_progress_bar_tells_the_time_left(monkeypatch):
    clock = iter([0.0, 10.0, 20.0])  # start, then 10 s per 40 iterations
    monkeypatch.setattr(progress.time, "monotonic", lambda: next(clock))
    stream = io.StringIO()
    bar = ProgressBar(400, "fit", stream=stream)
    bar(40, 1.0)
    assert "40/400  objective 1.0000  10.0 s, at most 1 min 30 s left" in stream.getvalue()
    bar(80, 1.0)
    assert "at most 1 min 20 s left" in stream.getvalue()


# ----------------------------------------------------------------- prediction


def _motion_frames(path) -> int:
    return len(gpdm.mocap.load_bvh(path))


def test_generate_mean_prediction_to_bvh_reads_back(work, capsys):
    path = work / "new.bvh"
    status, out, err = _run(capsys, "generate", work / "w.gpdm", "--steps", "12", "-o", path)
    assert status == 0, err
    assert "12 generated frames (mean)" in out
    motion = gpdm.mocap.load_bvh(path)
    assert len(motion) == 12 and motion.fps == 60.0
    saved = load_file(work / "w.gpdm")
    X = saved.model.simulate(saved.model.X_[0][-1], 12)
    expected = saved.encoder.inverse_transform(saved.model.reconstruct(X)[0])
    np.testing.assert_allclose(motion.positions(), expected.positions(), atol=1e-6)


def test_generate_reports_how_its_last_half_moves(work, capsys, monkeypatch):
    monkeypatch.setattr(gpdm.cli, "CHUNK_STEPS", 7)  # the kept tail spans several chunks
    path = work / "checked.npy"
    status, out, err = _run(capsys, "generate", work / "w.gpdm", "--steps", "40", "-o", path)
    assert status == 0, err
    saved = load_file(work / "w.gpdm")
    model, rate = saved.model, saved.metadata["encoder"]["fps"]
    reference = scores.training_poses(model.state_)
    summary, warning = report.generation_check(model, reference, np.load(path)[-20:], rate=rate)
    assert f"40 generated frames (mean); {summary}" in out
    assert summary.startswith("over the last 20 frames: pace ")
    assert (warning is None) == (f"{path}: the generated motion" not in err)
    status, out, _ = _run(capsys, "generate", work / "w.gpdm", "--steps", "19", "-o", path)
    assert status == 0 and out.strip().endswith("19 generated frames (mean)")  # too few to tell


def test_checked_frames_are_the_last_half_within_bounds():
    assert [report.checked_frames(n) for n in (2, 19, 20, 41, 999, 1000, 10**6)] == [
        0,
        0,
        10,
        20,
        499,
        500,
        500,
    ]


def test_generation_check_names_what_went_wrong_and_what_to_try(work):
    model = load_file(work / "w.gpdm").model
    reference = scores.training_poses(model.state_)
    (R,) = reference
    summary, warning = report.generation_check(model, reference, R)  # the training motion
    assert "pace 1.00 of the training motion's, 0.00 of its steps" in summary and warning is None
    cases = {
        "comes to rest": np.repeat(R[:1], 10, axis=0),
        "speeds up": R[::3],
        "drifts away from the training motion": R + 1e3 * np.abs(R).max(),
        "cannot be measured against the training motion": np.where(R > R.mean(), np.nan, R),
    }
    chosen = model.state_.settings.dynamics_choice
    for fault, generated in cases.items():
        _, warning = report.generation_check(model, reference, generated)
        faults = warning.split(" (")[0]
        assert faults == f"the generated motion {fault}", warning
        assert f"another `gpdm fit --dynamics-choice` than this model's {chosen!r}" in warning
        assert "--start" in warning
        assert "the learned dynamics' mean leads away from the training motion" in warning
    # the same steps taken at half the rate: slower than the training motion (pace 0.25-0.75)
    at = np.arange(0, len(R) - 1, 0.5)
    slow = R[at.astype(int)] + (at % 1)[:, None] * np.diff(R, axis=0)[at.astype(int)]
    assert scores.FROZEN < scores.pace(slow, R) < 1 / scores.PACE_GOOD
    _, warning = report.generation_check(model, reference, slow, "hmc")
    assert warning.startswith("the generated motion slows down")
    assert "the trajectory goes away from the training motion" in warning
    fixed = gpdm.GPDM(learning="fixed", max_iter=2).fit(R)
    _, warning = report.generation_check(
        fixed, scores.training_poses(fixed.state_), np.repeat(R[:1], 10, axis=0)
    )
    assert "refit with the default learning" in warning and "--dynamics-choice" not in warning


def test_generation_check_of_too_few_frames_warns_and_does_not_raise(work):
    """At 120 Hz the pace compares frames 12 apart: ten generated frames hold no such pair,
    so the check says it cannot measure them (a warning after the files are written), and
    raises nothing."""
    model = load_file(work / "w.gpdm").model
    reference = scores.training_poses(model.state_)
    summary, warning = report.generation_check(model, reference, reference[0][:10], rate=120.0)
    assert "pace nan" in summary
    assert warning.startswith("the generated motion cannot be measured against the training")


def test_generation_check_says_where_the_training_motion_rests(work):
    """Coming to rest near the data where the training motion itself rests (a golf swing
    ends standing: its last 0.3 s at under half its pace) is said to be what the motion does
    there, not blamed on the dynamics; resting far off, or where the training motion moves,
    gets the usual warning."""
    model = load_file(work / "w.gpdm").model
    (R,) = scores.training_poses(model.state_)
    still_end = np.vstack([R[:-20], np.repeat(R[-21:-20], 20, axis=0)])  # its last 20 held
    rest = np.repeat(still_end[-1:], 10, axis=0)
    away = R + 1e3 * np.abs(R).max()
    _, warning = report.generation_check(model, [away, still_end], rest)
    assert warning.startswith("the generated motion comes to rest")
    t = len(R) - 1  # the last of the held frames, all equally near
    there = scores.local_pace(still_end, t)
    assert there < scores.REST_PACE
    expected = f"It ends near frame {t} of training sequence 2, where the training motion"
    assert f"{expected} itself moves at {there:.2f} of its pace" in warning
    assert "--dynamics-choice" not in warning and "--start" in warning
    for reference, generated in [
        ([still_end], rest + 1e3 * np.abs(R).max()),  # at rest, but far off
        ([R], np.repeat(R[-1:], 10, axis=0)),  # where the training motion keeps moving
    ]:
        _, warning = report.generation_check(model, reference, generated)
        assert "It ends near frame" not in warning and "--dynamics-choice" in warning


def test_generate_to_csv_npy_and_amc(work, capsys):
    for model, name in [("w", "new.csv"), ("w", "new.npy"), ("amc", "new.amc")]:
        status, _, err = _run(
            capsys,
            "generate",
            work / f"{model}.gpdm",
            "--steps",
            "6",
            "--start",
            "5",
            "-o",
            work / name,
        )
        assert status == 0, err
    csv = (work / "new.csv").read_text().splitlines()
    assert csv[0].split(",")[:2] == ["root.tx", "root.ty"] and len(csv) == 7
    Y = np.load(work / "new.npy")
    assert Y.shape == (6, 62) and Y.dtype == np.float64
    np.testing.assert_allclose(np.array([[float(v) for v in r.split(",")] for r in csv[1:]]), Y)
    amc = gpdm.mocap.load_amc(work / "new.asf", work / "new.amc")
    assert len(amc) == 6


def test_generate_start_choices_and_errors(work, capsys):
    from gpdm.cli import start_state

    X = np.arange(12.0).reshape(6, 2)
    np.testing.assert_array_equal(start_state(X, "last", 1), X[5])
    np.testing.assert_array_equal(start_state(X, "first", 2), X[0:2])
    np.testing.assert_array_equal(start_state(X, "3", 2), X[2:4])
    for spec, message in [("9", r"frame in 0\.\.5"), ("middle", "'last', 'first' or a frame")]:
        with pytest.raises(ValueError, match=message):
            start_state(X, spec, 1)
    status, _, err = _run(
        capsys, "generate", work / "w.gpdm", "--steps", "4", "--samples", "2", "-o", work / "x.bvh"
    )
    assert "needs --method hmc" in _one_line_error(status, err)
    status, _, err = _run(capsys, "generate", work / "w.gpdm", "--steps", "0", "-o", work / "x.bvh")
    assert "--steps: expected an integer >= 1, got '0'" in _one_line_error(status, err)
    assert not (work / "x.bvh").exists()


def test_generate_hmc_samples_write_numbered_files(work, capsys):
    status, out, err = _run(
        capsys,
        "generate",
        work / "w.gpdm",
        "--steps",
        "4",
        "--method",
        "hmc",
        "--samples",
        "2",
        "--seed",
        "1",
        "-o",
        work / "s.npy",
    )
    assert status == 0, err
    a, b = np.load(work / "s-1.npy"), np.load(work / "s-2.npy")
    assert a.shape == b.shape == (4, 62) and not np.array_equal(a, b)
    assert out.count("generated frames (hmc)") == 2


def test_generate_optimized_trajectory(work, capsys):
    status, _, err = _run(
        capsys,
        "generate",
        work / "w.gpdm",
        "--steps",
        "8",
        "--method",
        "optimize",
        "-o",
        work / "o.bvh",
    )
    assert status == 0, err
    assert _motion_frames(work / "o.bvh") == 8


def test_forecast_continues_a_motion(work, capsys):
    walk = gpdm.mocap.load_bvh(work / "walk.bvh")
    gpdm.mocap.save_bvh(work / "start.bvh", walk[:20])
    status, out, err = _run(
        capsys,
        "forecast",
        work / "w.gpdm",
        work / "start.bvh",
        "--horizon",
        "7",
        "-o",
        work / "f.bvh",
    )
    assert status == 0, err
    assert "7 forecast frames after 20 observed" in out
    future = gpdm.mocap.load_bvh(work / "f.bvh")
    assert len(future) == 7
    # The root carries on from the observed motion, not from the training start.
    root = walk.skeleton.root.name
    last = walk[:20].column(f"{root}.tz")[-1]
    assert (
        abs(future.column(f"{root}.tz")[0] - last)
        < 3 * abs(np.diff(walk.column(f"{root}.tz"))).max()
    )
    status, _, err = _run(
        capsys,
        "forecast",
        work / "w.gpdm",
        work / "start.bvh",
        "--horizon",
        "7",
        "--with-observed",
        "-o",
        work / "f.csv",
    )
    assert status == 0, err
    assert len((work / "f.csv").read_text().splitlines()) == 1 + 27


def test_forecast_averages_sampled_paths_or_mean_predicts(work, capsys):
    Y = np.load(work / "walk.npy")[:20]
    np.save(work / "start.npy", Y)
    model = load_file(work / "w.gpdm").model
    for options, expected in [
        ([], model.forecast(Y, 5)),
        (["--samples", "0"], model.forecast(Y, 5, samples=0)),
        (["--samples", "16", "--seed", "2"], model.forecast(Y, 5, samples=16, seed=2)),
        (["--optimize"], model.forecast(Y, 5, optimize=True)),
    ]:
        argv = ["forecast", work / "w.gpdm", work / "start.npy", "--horizon", "5", *options]
        status, _, err = _run(capsys, *argv, "-o", work / "f.npy")
        assert status == 0, err
        np.testing.assert_allclose(np.load(work / "f.npy"), expected, rtol=1e-9, atol=1e-9)
    status, _, err = _run(capsys, *argv, "--samples", "4", "-o", work / "g.npy")
    assert "--samples: 4 belongs to the averaged forecast" in _one_line_error(status, err)
    assert not (work / "g.npy").exists()


def test_fill_checks_its_frames_before_any_work(work, capsys):
    for spec, message in [
        ("40:x", "frame ranges"),
        ("25:40", "past the end of the motion"),
        ("1:30", "leaves no frame observed"),  # frame 0 reads frame 1's root position
    ]:
        status, _, err = _run(
            capsys,
            "fill",
            work / "w.gpdm",
            work / "walk.bvh",
            "--missing",
            spec,
            "-o",
            work / "x.bvh",
        )
        assert message in _one_line_error(status, err)


def test_fit_with_a_gap_then_fill_it(work, capsys):
    status, _, err = _run(
        capsys,
        "fit",
        work / "walk.csv",
        "--missing",
        "10:16",
        "--bounds",
        "1e-6:1e4",
        "--dynamics-choice",
        "learned",  # every α learned, inside the box
        "--max-iter",
        "20",
        "-o",
        work / "gap.gpdm",
    )
    assert status == 0, err
    saved = load_file(work / "gap.gpdm")
    assert saved.model.missing_[0][10:16].all() and saved.model.missing_[0].sum() == 6
    assert saved.model.alpha_.max() <= 1e4 and saved.model.beta_.max() <= 1e4
    status, out, err = _run(
        capsys,
        "fill",
        work / "gap.gpdm",
        work / "walk.csv",
        "--missing",
        "10:16",
        "-o",
        work / "filled.csv",
    )
    assert status == 0, err
    assert "6 of 30 frames filled in" in out
    original = np.load(work / "walk.npy")
    filled = np.loadtxt(work / "filled.csv", delimiter=",", skiprows=1)
    assert filled.shape == original.shape
    keep = np.ones(FRAMES, bool)
    keep[10:16] = False
    np.testing.assert_allclose(filled[keep], original[keep], rtol=1e-12)
    assert not np.allclose(filled[~keep], original[~keep])
    status, _, err = _run(capsys, "fit", work / "walk.csv", "--bounds", "5:1", "-o", work / "b")
    assert "expected LOW:HIGH" in _one_line_error(status, err)


def test_missing_frames_cover_frames_whose_root_velocity_reads_a_gap(work):
    encoder = load_file(work / "w.gpdm").encoder
    mask = np.zeros(12, bool)
    mask[5:8] = True
    expected = mask.copy()
    expected[4] = True  # v_4 = p_5 - p_4
    np.testing.assert_array_equal(encoder.missing_frames(mask), expected)
    end = np.zeros(12, bool)
    end[10] = True  # the last row's velocity is a copy of v_10 = p_11 - p_10
    np.testing.assert_array_equal(np.flatnonzero(encoder.missing_frames(end)), [9, 10, 11])
    with pytest.raises(gpdm.InputError, match="leaves no frame observed"):
        encoder.missing_frames(np.arange(12) % 2 == 0)


def test_fill_from_python_and_from_the_command_agree(work, capsys):
    """`fill_missing(..., encoder=)` on encoded motion is what `gpdm fill` does."""
    args = ("--missing", "10:16", "--max-iter", "10", "-o", work / "same.gpdm")
    assert _run(capsys, "fit", work / "walk.bvh", *args)[0] == 0
    status, _, err = _run(
        capsys,
        "fill",
        work / "same.gpdm",
        work / "walk.bvh",
        "--missing",
        "10:16",
        "-o",
        work / "same.csv",
    )
    assert status == 0, err
    saved = load_file(work / "same.gpdm")
    Y = saved.encoder.transform(gpdm.mocap.load_bvh(work / "walk.bvh"))
    lost = np.zeros(len(Y), bool)
    lost[10:16] = True
    filled = saved.model.fill_missing(
        np.where(lost[:, None], np.nan, Y), lost, encoder=saved.encoder
    )
    np.testing.assert_array_equal(filled[9, 3:], Y[9, 3:])  # only frame 9's velocity moved
    # the command then puts the root where the input has it outside the gap
    walk = gpdm.mocap.load_bvh(work / "walk.bvh")
    decoded = saved.encoder.inverse_transform(filled, start=_root(walk)[0])
    pinned = saved.encoder.transform(saved.encoder.pin_root(decoded, walk, lost))
    from_cli = np.loadtxt(work / "same.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(pinned, from_cli, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(from_cli[:, 3:], filled[:, 3:], rtol=1e-9, atol=1e-9)
    gap = slice(9, 16)  # the gap's root steps end where the walk is after it
    np.testing.assert_allclose(from_cli[gap, :3].sum(axis=0), Y[gap, :3].sum(axis=0), atol=1e-9)


def _root(motion) -> np.ndarray:
    return np.column_stack([motion.column(f"root.t{a}") for a in "xyz"])


def test_fill_a_motion_treats_the_frame_before_the_gap_as_missing(work, capsys):
    args = ("--missing", "10:16", "--max-iter", "10")
    status, _, err = _run(capsys, "fit", work / "walk.bvh", *args, "-o", work / "mg.gpdm")
    assert status == 0, err
    np.testing.assert_array_equal(
        np.flatnonzero(load_file(work / "mg.gpdm").model.missing_[0]), range(9, 16)
    )
    status, out, err = _run(
        capsys,
        "fill",
        work / "mg.gpdm",
        work / "walk.bvh",
        "--missing",
        "10:16",
        "-o",
        work / "mg.bvh",
    )
    assert status == 0, err
    assert f"6 of {FRAMES} frames filled in (and the root velocity of 1 before)" in out
    walk, filled = (gpdm.mocap.load_bvh(work / n) for n in ("walk.bvh", "mg.bvh"))
    joints = [k for k, c in enumerate(walk.channels) if not c.startswith(walk.skeleton.root.name)]
    # the frame before the gap keeps its observed joint angles; the gap's are estimated
    np.testing.assert_allclose(filled.frames[9, joints], walk.frames[9, joints], atol=1e-4)
    assert not np.allclose(filled.frames[12, joints], walk.frames[12, joints], atol=1e-2)
    # the root is where it was outside the gap, and the filled path joins it at both ends
    outside = np.r_[0:10, 16:FRAMES]
    np.testing.assert_allclose(_root(filled)[outside], _root(walk)[outside], atol=1e-4)
    step = np.abs(np.diff(_root(walk), axis=0)).max()
    assert np.abs(np.diff(_root(filled)[9:17], axis=0)).max() < 3 * step


def test_fill_from_frame_0_keeps_the_observed_frames_in_place(work, capsys):
    """A gap at the start: the root is anchored at the first observed frame, not at frame 0."""
    walk = gpdm.mocap.load_bvh(work / "walk.bvh")
    frames = walk.frames.copy()
    frames[:3] = 0.0  # lost frames: garbage
    gpdm.mocap.save_bvh(work / "lost0.bvh", dataclasses.replace(walk, frames=frames))
    model = ("--missing", "0:3", "--max-iter", "10", "-o", work / "m0.gpdm")
    assert _run(capsys, "fit", work / "walk.bvh", *model)[0] == 0
    status, out, err = _run(
        capsys,
        "fill",
        work / "m0.gpdm",
        work / "lost0.bvh",
        "--missing",
        "0:3",
        "-o",
        work / "f0.bvh",
    )
    assert status == 0, err
    assert f"3 of {FRAMES} frames filled in" in out
    np.testing.assert_allclose(
        _root(gpdm.mocap.load_bvh(work / "f0.bvh"))[3:], _root(walk)[3:], atol=1e-4
    )


def test_cli_root_rotation_errors(work, capsys):
    status, _, err = _run(
        capsys, "fit", work / "walk.npy", "--root-rotation", "rotvec", "-o", work / "x.gpdm"
    )
    assert "applies to motion inputs (AMC, BVH), got pose matrices" in _one_line_error(status, err)


def test_demo_runs_offline_and_writes_its_files(tmp_path, capsys, monkeypatch):
    import socket

    def no_network(*args, **kwargs):
        raise OSError("the demo must not use the network")

    monkeypatch.setattr(socket.socket, "connect", no_network)
    out_dir = tmp_path / "demo"
    status, out, err = _run(capsys, "demo", "-o", out_dir, "--frames", "40", "--max-iter", "15")
    assert status == 0, err
    names = ("walk.gpdm", "generated.bvh", "walk.gif", "latent.png")
    for name in names:
        assert str(out_dir / name) in out or name in out
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(names)
    assert load_file(out_dir / "walk.gpdm").model.n_iter_ == 15
    assert "opens in Blender); over the last 20 frames: pace " in out
    assert _motion_frames(out_dir / "generated.bvh") == 40
    with Image.open(out_dir / "walk.gif") as gif:
        assert gif.n_frames == 20 and gif.size == (480, 272)
    with Image.open(out_dir / "latent.png") as png:
        assert png.size == (640, 560)


def test_demo_checks_its_outputs_before_any_work(tmp_path, capsys):
    folder = tmp_path / "demo"
    (folder / "walk.gif").mkdir(parents=True)  # a folder where a picture goes
    status, _, err = _run(capsys, "demo", "-o", folder, "--frames", "40", "--max-iter", "3")
    assert "walk.gif: is a folder" in _one_line_error(status, err)
    assert sorted(p.name for p in folder.iterdir()) == ["walk.gif"]
    (tmp_path / "file").write_text("mine")
    status, _, err = _run(capsys, "demo", "-o", tmp_path / "file")
    assert "demo writes into a folder" in _one_line_error(status, err)
    assert (tmp_path / "file").read_text() == "mine"


@pytest.mark.parametrize("error", [ValueError("operands could not be broadcast"), KeyError("x")])
def test_internal_errors_are_reported_as_bugs(work, capsys, monkeypatch, error):
    """Only user errors exit 2 with one line; anything else is a bug: exit 1 and a traceback."""

    def broken(*args, **kwargs):
        raise error

    monkeypatch.setattr(gpdm.report, "format_info", broken)
    status, _, err = _run(capsys, "info", work / "w.gpdm")
    assert status == 1
    assert "Traceback" in err and "please report it" in err.splitlines()[-1]


def test_input_errors_from_the_library_exit_2(work, capsys, monkeypatch):
    def bad(*args, **kwargs):
        raise gpdm.InputError("X: expected something else")

    monkeypatch.setattr(gpdm.report, "format_info", bad)
    status, _, err = _run(capsys, "info", work / "w.gpdm")
    assert _one_line_error(status, err) == "gpdm info: error: X: expected something else"
