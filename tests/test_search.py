"""Model selection and batch fitting (`gpdm.search`, `gpdm.scores`): protocols, resume, engines."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time

import numpy as np
import pytest

import gpdm
from gpdm import scores
from gpdm.errors import InputError
from gpdm.search import ResumeFile, expand_grid, fit_each, search, split_data

GRID = {"latent_dim": [2, 3], "dynamics": ["linear+rbf", "rbf"]}
BASE = {"max_iter": 15}


@pytest.fixture(scope="module")
def Y() -> np.ndarray:
    encoder = gpdm.mocap.PoseEncoder(preset="all")
    return encoder.fit_transform(gpdm.datasets.synthetic_walk(50, seed=3))


def _table(result) -> list[dict]:
    """The records without their times (which differ from run to run)."""
    return [{k: v for k, v in r.items() if k != "seconds"} for r in result.records]


def _same_tables(a, b, rtol=1e-6) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            if isinstance(ra[k], float):
                assert ra[k] == pytest.approx(rb[k], rel=rtol, abs=1e-9, nan_ok=True), k
            else:
                assert ra[k] == rb[k], k


# ----------------------------------------------------------------- scores


def test_pace_and_near_of_the_training_motion_and_of_a_frozen_pose(Y):
    replay = scores.near_and_pace(Y, Y)
    assert replay["near"] == 0 and replay["pace"] == pytest.approx(1.0)
    assert replay["generation"] == pytest.approx(0.0, abs=1e-12)
    frozen = scores.near_and_pace(np.repeat(Y[:1], 20, axis=0), Y)
    assert frozen["pace"] == 0 and not scores.good(frozen)
    assert frozen["generation"] == pytest.approx(-math.log(scores.AT_REST) / math.log(4 / 3))
    twice = scores.near_and_pace(Y[::2], Y)  # every other frame: about twice as fast
    assert twice["generation"] == pytest.approx(
        max(twice["near"] / 2, abs(math.log(twice["pace"])) / math.log(4 / 3))
    )
    assert scores.good(replay) and scores.good({"near": 2.0, "pace": 0.75})
    assert not scores.good({"near": 2.01, "pace": 1.0}) and not scores.good(
        {"near": 0, "pace": 1.34}
    )


def test_pace_compares_poses_a_tenth_of_a_second_apart(Y):
    """``pace`` is the mean distance between poses round(0.1 s x rate) frames apart over the
    same within the training sequence: a naive loop over the pairs gives the same, and the
    stride follows the rate (6 frames at 60 Hz, 3 at 30 Hz, 12 at 120 Hz, at least 1)."""
    assert [scores.stride(r) for r in (60, 30, 120, 24, 1, None)] == [6, 3, 12, 2, 1, 6]
    generated = Y[::-1][5:] * 1.5
    for rate, k in [(60.0, 6), (30.0, 3), (120.0, 12)]:
        moved = [np.linalg.norm(generated[i + k] - generated[i]) for i in range(len(generated) - k)]
        seen = [np.linalg.norm(Y[i + k] - Y[i]) for i in range(len(Y) - k)]
        assert scores.pace(generated, Y, rate) == pytest.approx(np.mean(moved) / np.mean(seen))
    with pytest.raises(InputError, match="rate: expected a positive frame rate"):
        scores.pace(Y, Y, 0.0)
    with pytest.raises(InputError, match="compares poses 6 frames apart"):
        scores.pace(Y[:4], Y)


def test_pace_and_near_take_steps_within_each_training_sequence(Y):
    """Against a list of sequences the distances are taken within each; the jump from one
    sequence's end to the next one's start is not a step."""
    far = Y + 1e3
    two = scores.near_and_pace(Y, [Y, far])
    strided = np.concatenate([scores.frame_steps(Y, 6), scores.frame_steps(far, 6)])
    assert two["pace"] == pytest.approx(np.mean(scores.frame_steps(Y, 6)) / np.mean(strided))
    assert two["near"] == pytest.approx(0.0, abs=1e-9)
    joined = scores.near_and_pace(Y, np.concatenate([Y, far]))  # one sequence: the jump counts
    assert joined["pace"] < 0.5 * two["pace"]


def test_local_pace_is_the_strided_pace_over_a_third_of_a_second(Y):
    k, width = 6, 18  # 0.1 s and 0.3 s at 60 Hz
    whole = np.mean(scores.frame_steps(Y, k))
    assert scores.local_pace(Y, 20) == pytest.approx(
        np.mean(scores.frame_steps(Y[11:29], k)) / whole
    )
    assert scores.local_pace(Y, len(Y) - 1) == pytest.approx(
        np.mean(scores.frame_steps(Y[-width:], k)) / whole
    )
    assert scores.local_pace(Y, 0) == scores.local_pace(Y, 5)  # the first 18 frames
    resting = np.vstack([Y, np.repeat(Y[-1:], 20, axis=0)])
    assert scores.local_pace(resting, len(resting) - 1) == 0 < scores.REST_PACE


def test_fill_positions_follow_tpami_table_2():
    # 50 frames with 31 missing: starts 4..15 (0-based), TPAMI's k = 5..16
    assert scores.fill_positions(50, 31) == list(range(4, 16))
    assert scores.fill_positions(20, 3) == sorted({round(k) for k in np.linspace(4, 13, 12)})
    with pytest.raises(InputError, match="at least 39 frames"):
        scores.fill_positions(30, 31)


def test_forecast_and_fill_errors_equal_naive_loops(Y):
    model = gpdm.GPDM(max_iter=15).fit(Y[:40])
    starts = scores.forecast_starts(len(Y), 40, 4, 6)
    assert starts == [40, 41, 42, 43, 44, 45]
    naive = [np.linalg.norm(model.forecast(Y[t - 5 : t + 1], 4)[-1] - Y[t + 4]) for t in starts]
    assert scores.forecast_error(model, Y, starts, 4, 6) == pytest.approx(
        np.sqrt(np.mean(np.square(naive)))
    )
    segment = Y[30:]
    errs = []
    for k in scores.fill_positions(len(segment), 5):
        mask = np.zeros(len(segment), bool)
        mask[k : k + 5] = True
        filled = model.fill_missing(segment, mask)
        errs.append(np.sqrt(np.mean(np.sum((filled[mask] - segment[mask]) ** 2, 1))))
    assert scores.fill_error(model.fill_missing, segment, 5) == pytest.approx(np.mean(errs))


# ----------------------------------------------------------------- grid and checks


def test_expand_grid_is_the_product_of_each_mapping():
    assert expand_grid({"a": [1, 2], "b": ["x"]}) == [{"a": 1, "b": "x"}, {"a": 2, "b": "x"}]
    assert expand_grid([{"a": [1]}, {"b": [2, 3]}]) == [{"a": 1}, {"b": 2}, {"b": 3}]
    for bad in ({"a": []}, {"a": "rbf"}, [], [3]):
        with pytest.raises(InputError, match="grid"):
            expand_grid(bad)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"grid": {"latentdim": [2]}}, "unknown setting 'latentdim'"),
        ({"grid": {"latent_dim": [2, 0]}}, "latent_dim=0: latent_dim: expected an integer"),
        ({"grid": {"latent_dim": [80]}}, "latent_dim=80: latent_dim: expected 1 <= latent_dim"),
        ({"grid": {"dynamics": ["rbf", None]}}, "'forecast' needs dynamics"),
        ({"grid": {"learning": ["fixed"], "dynamics": ["rbf"]}}, "learning='fixed'"),
        ({"grid": {"latent_dim": [2, 2]}}, "appears more than once"),
        ({"grid": GRID, "score": "speed"}, "expected one of forecast, fill, generation"),
        ({"grid": GRID, "score": "fill", "gap": 40}, "a gap of 40 frames"),
        ({"grid": GRID, "horizon": 30}, "no start with a target 30 frames ahead"),
        ({"grid": GRID, "validation": 1.5}, "expected a fraction in"),
        ({"grid": GRID, "n_jobs": 0}, "n_jobs: expected a number of processes"),
        ({"grid": GRID, "scheduler": 3}, "scheduler: expected a distributed.Client"),
    ],
)
def test_a_bad_search_is_refused_before_any_fit(Y, monkeypatch, kwargs, message):
    def no_fit(*args, **kw):
        raise AssertionError("a fit started")

    monkeypatch.setattr(gpdm.GPDM, "fit", no_fit)
    with pytest.raises(InputError, match=message):
        search(Y, settings=BASE, **kwargs)


def test_ray_without_ray_is_a_clear_error(Y, monkeypatch):
    pytest.importorskip("distributed")  # not needed here: only that ray is absent
    try:
        import ray  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match="Ray is not installed"):
            search(Y, {"latent_dim": [2]}, settings=BASE, scheduler="ray", score="generation")
    else:  # with Ray installed, its backend runs the search
        result = search(Y, {"latent_dim": [2]}, settings=BASE, scheduler="ray", refit=False)
        assert math.isfinite(result.records[0]["forecast"])


# ----------------------------------------------------------------- the search


def test_search_scores_every_setting_as_a_direct_fit_does(Y):
    result = search(Y, GRID, settings=BASE, score=["forecast", "fill", "generation"], gap=4)
    split = split_data(Y, 0.25)
    assert [len(s) for s in split.train] == [38] and [len(s) for s in split.held_out] == [12]
    assert [{k: r[k] for k in GRID} for r in result.records] == expand_grid(GRID)
    for record, combo in zip(result.records, expand_grid(GRID)):
        model = gpdm.GPDM(**BASE, **combo).fit(split.train[0])
        starts = scores.forecast_starts(len(Y), 38, 8, 10)
        assert record["forecast"] == pytest.approx(scores.forecast_error(model, Y, starts, 8, 10))
        assert record["fill"] == pytest.approx(
            scores.fill_error(model.fill_missing, split.held_out[0], 4)
        )
        g = scores.generation_measure(model, split.train[0], model.X_[0][-1:])
        assert record["pace"] == pytest.approx(g["pace"])
        assert record["generation"] == pytest.approx(g["generation"])
        assert record["n_iter"] == model.n_iter_ and record["error"] == ""
    best = min(result.records, key=lambda r: r["forecast"])
    assert result.best == {k: best[k] for k in GRID}
    refit = gpdm.GPDM(**BASE, **result.best).fit(Y)  # on all the data
    np.testing.assert_allclose(result.model.X_[0], refit.X_[0], rtol=1e-8, atol=1e-10)
    table = result.to_markdown().splitlines()
    assert table[0].startswith("| latent_dim | dynamics | forecast | fill | generation | near")
    assert f"**{best['forecast']:.4g}**" in table[2]
    csv = result.to_csv().splitlines()
    assert csv[0].split(",")[:3] == ["latent_dim", "dynamics", "forecast"] and len(csv) == 5


def test_held_out_sequences_and_a_score_of_ones_own(Y):
    def last_pose_error(model, held_out):
        return float(np.linalg.norm(model.reconstruct(model.X_[0][-1:])[0][0] - held_out[0][0]))

    result = search(
        Y[:35], {"latent_dim": [2, 3]}, validation=[Y[35:]], score=last_pose_error, settings=BASE
    )
    for record in result.records:
        model = gpdm.GPDM(**BASE, latent_dim=record["latent_dim"]).fit(Y[:35])
        assert record["last_pose_error"] == pytest.approx(last_pose_error(model, [Y[35:]]))
    # refitted on all the data: the training sequence and the held-out one
    assert [len(X) for X in result.model.X_] == [35, 15]
    # a grid value replaces a common setting of the same name
    again = search(
        Y[:35],
        {"latent_dim": [2]},
        validation=[Y[35:]],
        score=last_pose_error,
        settings=BASE | {"latent_dim": 3},
    )
    assert again.records[0]["last_pose_error"] == result.records[0]["last_pose_error"]
    assert again.model.latent_dim == 2


def test_a_failed_fit_is_recorded_and_ranked_last(Y, monkeypatch):
    real_fit = gpdm.GPDM.fit

    def fit(self, *args, **kwargs):
        if self.latent_dim == 3:
            raise np.linalg.LinAlgError("not positive definite")
        return real_fit(self, *args, **kwargs)

    monkeypatch.setattr(gpdm.GPDM, "fit", fit)
    result = search(Y, {"latent_dim": [3, 2]}, settings=BASE, score="generation")
    failed, _ = result.records
    assert (
        math.isnan(failed["generation"])
        and "LinAlgError: not positive definite" in (failed["error"])
    )
    assert result.best == {"latent_dim": 2}
    assert result.to_markdown().splitlines()[-1].startswith("| 3 |")


# ----------------------------------------------------------------- resume


def test_a_search_resumes_from_its_file_and_refuses_another_search(Y, tmp_path, monkeypatch):
    path = tmp_path / "search.jsonl"
    first = search(Y, {"latent_dim": [2]}, settings=BASE, score="generation", resume=path)
    calls = []
    real_fit = gpdm.GPDM.fit
    monkeypatch.setattr(
        gpdm.GPDM, "fit", lambda self, *a, **k: calls.append(1) or real_fit(self, *a, **k)
    )
    second = search(Y, {"latent_dim": [2, 3]}, settings=BASE, score="generation", resume=path)
    assert len(calls) == 2  # the new setting, and the refit of the best; latent_dim=2 was kept
    assert second.records[0] == first.records[0]
    assert len(path.read_text().splitlines()) == 3  # header and two records
    with pytest.raises(InputError, match="other data"):
        search(Y[:-1], {"latent_dim": [2]}, settings=BASE, score="generation", resume=path)
    with pytest.raises(InputError, match="other data"):
        search(Y, {"latent_dim": [2]}, settings={"max_iter": 16}, score="generation", resume=path)


def test_a_cut_last_line_is_fitted_again_and_garbage_is_refused(Y, tmp_path):
    path = tmp_path / "search.jsonl"
    search(Y, {"latent_dim": [2, 3]}, settings=BASE, score="generation", resume=path, refit=False)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:2]) + "\n" + lines[2][:40])  # a crash while writing
    again = search(Y, {"latent_dim": [2, 3]}, settings=BASE, score="generation", resume=path)
    assert len(path.read_text().splitlines()) == 3 and path.read_text().endswith("\n")
    assert all(math.isfinite(r["generation"]) for r in again.records)
    for text, message in (
        ("garbage\n", "not a gpdm search resume file"),
        (lines[0] + "\n{\n", "line 2"),
    ):
        path.write_text(text)
        with pytest.raises(InputError, match=message):
            search(Y, {"latent_dim": [2]}, settings=BASE, score="generation", resume=path)
    assert isinstance(ResumeFile(tmp_path / "new.jsonl", "x").load(), dict)


def test_an_interrupted_search_keeps_what_was_done(Y, tmp_path):
    path = tmp_path / "search.jsonl"
    calls = []

    def interrupting(model, held_out):  # Ctrl-C during the second fit's score, once
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return 1.0

    with pytest.raises(KeyboardInterrupt):
        search(Y, {"latent_dim": [2, 3]}, settings=BASE, score=interrupting, resume=path)
    records = [json.loads(line) for line in path.read_text().splitlines()[1:]]
    assert [r["latent_dim"] for r in records] == [2]  # the finished fit, and only it
    result = search(Y, {"latent_dim": [2, 3]}, settings=BASE, score=interrupting, resume=path)
    assert [r["interrupting"] for r in result.records] == [1.0, 1.0]


# ----------------------------------------------------------------- engines


def test_two_local_processes_give_the_same_table(Y):
    one = search(Y, GRID, settings=BASE, score="generation", refit=False)
    two = search(Y, GRID, settings=BASE, score="generation", refit=False, n_jobs=2)
    _same_tables(_table(one), _table(two))


def test_fit_each_fits_one_model_per_sequence(Y):
    done = []
    models = fit_each([Y[:30], Y[20:]], BASE, n_jobs=2, done=lambda i, m: done.append(i))
    assert sorted(done) == [0, 1]
    for model, part in zip(models, (Y[:30], Y[20:])):
        alone = gpdm.GPDM(**BASE).fit(part)
        np.testing.assert_allclose(model.X_[0], alone.X_[0], rtol=1e-6, atol=1e-8)
    with pytest.raises(InputError, match="settings"):
        fit_each([Y], {"latentdim": 2})


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed", reason="pip install 'gpdm[dask]'")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        yield cluster


def test_a_dask_cluster_gives_the_local_table(Y, cluster):
    from distributed import Client

    local = search(Y, GRID, settings=BASE, score="generation", refit=False)
    with Client(cluster) as client:
        remote = search(Y, GRID, settings=BASE, score="generation", refit=False, scheduler=client)
    _same_tables(_table(local), _table(remote))
    by_address = search(
        Y,
        {"latent_dim": [2], "dynamics": ["linear+rbf"]},
        settings=BASE,
        score="generation",
        scheduler=cluster.scheduler_address,
    )
    _same_tables(_table(by_address), _table(local)[:1])


def test_a_killed_worker_loses_and_duplicates_nothing(Y, cluster, tmp_path):
    from distributed import Client

    grid = {"latent_dim": [2, 3], "seed": [0, 1, 2]}
    local = search(Y, grid, settings=BASE, score="generation", refit=False)
    path = tmp_path / "search.jsonl"
    with Client(cluster) as client:
        client.wait_for_workers(2)
        outcome: dict = {}

        def run():
            outcome["result"] = search(
                Y,
                grid,
                settings=BASE,
                score="generation",
                refit=False,
                scheduler=client,
                resume=path,
            )

        thread = threading.Thread(target=run)
        thread.start()
        victim = None
        deadline = time.monotonic() + 120
        while victim is None and time.monotonic() < deadline:
            busy = [w for w, tasks in client.processing().items() if tasks]
            victim = busy[0] if busy else None
            time.sleep(0.2)
        assert victim is not None, "no worker was ever busy"
        pid = client.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)  # the nanny starts a new worker; Dask retries its fit
        thread.join(timeout=600)
        assert not thread.is_alive()
    _same_tables(_table(outcome["result"]), _table(local))
    keys = [json.loads(line)["key"] for line in path.read_text().splitlines()[1:]]
    assert len(keys) == len(set(keys)) == 6


def test_an_unreachable_scheduler_is_a_clear_error_within_seconds(Y):
    pytest.importorskip("distributed", reason="pip install 'gpdm[dask]'")
    start = time.monotonic()
    with pytest.raises(InputError, match="no Dask scheduler answered within 5 s"):
        search(Y, {"latent_dim": [2]}, settings=BASE, scheduler="tcp://127.0.0.1:9")
    assert time.monotonic() - start < 30


# ----------------------------------------------------------------- the command


@pytest.fixture(scope="module")
def walks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walks")
    for seed in (1, 2):
        gpdm.mocap.save_bvh(folder / f"w{seed}.bvh", gpdm.datasets.synthetic_walk(50, seed=seed))
    return folder


def test_gpdm_search_writes_its_tables_plot_and_best_model(walks, tmp_path, capsys):
    from gpdm.cli import main
    from gpdm.io import load_model

    out = tmp_path / "sel"
    args = [str(walks), "--grid", "latent_dim=2,3", "--score", "generation", "--max-iter", "15"]
    assert main(["search", *args, "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [
        "best.gpdm",
        "results.csv",
        "results.md",
        "scores.png",
        "search.jsonl",
    ]
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0].startswith("latent_dim,generation,near,pace") and len(rows) == 3
    encoder = gpdm.mocap.PoseEncoder(preset="nips62")
    motions = [gpdm.mocap.load_bvh(walks / f"w{s}.bvh") for s in (1, 2)]
    Ys = encoder.fit_transform(motions)
    direct = search(
        Ys, {"latent_dim": [2, 3]}, settings=BASE | {"max_iter": 15}, score="generation"
    )
    for row, record in zip(rows[1:], direct.records):
        assert float(row.split(",")[1]) == pytest.approx(record["generation"])
    best = min(direct.records, key=lambda r: r["generation"])["latent_dim"]
    assert f"best by generation: latent_dim={best}" in printed
    saved = load_model(out / "best.gpdm").state
    assert saved.latent_dim == best and len(saved.X) == 2
    # run again: everything comes from search.jsonl
    assert main(["search", *args, "-o", str(out)]) == 0
    assert len((out / "search.jsonl").read_text().splitlines()) == 3


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--grid", "latent_dim"], "--grid: expected NAME=V1,V2"),
        (["--grid", "ltent_dim=2"], "unknown setting 'ltent_dim'"),
        (["--grid", "dynamics=none"], "'forecast' needs dynamics"),
        (["--grid", "latent_dim=2", "--score", "speed"], "expected one of forecast"),
        (["--grid", "latent_dim=2", "--jobs", "0"], "n_jobs: expected"),
        ([], "--grid: expected at least one"),
    ],
)
def test_gpdm_search_refuses_a_bad_grid_in_one_line(walks, tmp_path, capsys, extra, message):
    from gpdm.cli import main

    assert main(["search", str(walks), *extra, "-o", str(tmp_path / "sel")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "sel" / "results.csv").exists()


def test_grid_values_are_parsed_as_json_or_text():
    from gpdm.cli import _grid_entry

    assert _grid_entry("latent_dim=2,3") == ("latent_dim", [2, 3])
    assert _grid_entry("dynamics=linear+rbf,none") == ("dynamics", ["linear+rbf", None])
    assert _grid_entry("hyper-bounds=[1e-6,1e4],[1e-6,1e6]") == (
        "hyper_bounds",
        [(1e-6, 1e4), (1e-6, 1e6)],
    )
    assert _grid_entry("velocity=true,false") == ("velocity", [True, False])


def test_gpdm_fit_each_writes_one_model_per_file(walks, tmp_path):
    from gpdm.cli import main
    from gpdm.io import load_model

    out = tmp_path / "models"
    assert main(["fit-each", str(walks), "--max-iter", "15", "--jobs", "2", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["w1.gpdm", "w2.gpdm"]
    for seed in (1, 2):
        motion = gpdm.mocap.load_bvh(walks / f"w{seed}.bvh")
        Y = gpdm.mocap.PoseEncoder(preset="nips62").fit_transform(motion)
        alone = gpdm.GPDM(max_iter=15).fit(Y)
        saved = load_model(out / f"w{seed}.gpdm").state
        np.testing.assert_allclose(saved.X[0], alone.X_[0], rtol=1e-6, atol=1e-8)


def test_the_table_and_the_plot_of_a_search():
    from matplotlib.figure import Figure

    from gpdm.plots import search_scores
    from gpdm.search import SearchResult

    records = [
        {"key": "a", "latent_dim": 2, "dynamics": "rbf", "forecast": 3.0},
        {"key": "b", "latent_dim": 3, "dynamics": "rbf", "forecast": 1.0},
        {"key": "c", "latent_dim": 3, "dynamics": "linear", "forecast": math.nan},
    ]
    result = SearchResult(records, "forecast", ("latent_dim", "dynamics"), {"latent_dim": 3}, None)
    table = result.table()
    rows = table.to_dict("records") if hasattr(table, "to_dict") else table
    assert [list(r) for r in rows] == [["latent_dim", "dynamics", "forecast"]] * 3
    lines = result.to_markdown().splitlines()
    assert lines[2] == "| 3 | rbf | **1** |" and lines[-1] == "| 3 | linear | - |"
    fig = Figure()
    axes = search_scores(records, result.names, "forecast", fig)
    assert [ax.get_xlabel() for ax in axes] == ["latent_dim", "dynamics"]
    points, star = axes[0].collections
    assert len(points.get_offsets()) == 2  # the failed fit is left out
    np.testing.assert_allclose(star.get_offsets(), [[1.0, 1.0]])  # latent_dim=3 (x=1), score 1
