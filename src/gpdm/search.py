"""Model selection and batch fitting: many GPDM fits, in parallel, through joblib.

`search` fits every setting of a grid on training sequences, scores each on held-out data
(`gpdm.scores`: forecast, fill, generation, or a function of the caller's) and refits the best
on all the data; `fit_each` fits one model per sequence with the same settings. Both run
their fits through joblib:

- ``n_jobs`` local processes (joblib's loky backend; 1 = in this process, -1 = one per
  core), each held to one BLAS thread and one XLA thread so that workers do not fight over
  the cores;
- ``scheduler``: a Dask ``distributed.Client`` or a scheduler's address (``"tcp://host:8786"``,
  the optional extra ``pip install "gpdm[dask]"``) runs the same fits on a cluster; Dask
  retries a fit whose worker died; ``"ray"`` uses Ray's joblib backend where Ray is installed.

A search's results are kept as each fit finishes, one JSON line per setting, in the ``resume``
file; run again with the same file, it fits only the settings not yet there (a crash or
Ctrl-C loses nothing that was done). The file's first line identifies the data, the
held-out split, the scores and the common settings, and a file of another search is refused.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import itertools
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from .atomic import atomic_write
from .errors import InputError
from .model import GPDM
from .progress import ProgressBar
from .scores import (
    FILL_MARGIN,
    SCORES,
    fill_error,
    fill_positions,
    forecast_error,
    forecast_starts,
    generation_measure,
    stride,
)
from .settings import Settings
from .validate import as_sequences, check_count

#: the version of the resume file's format
RESUME_FORMAT = 1
#: seconds to wait for a Dask scheduler to answer
CONNECT_TIMEOUT = 5.0
#: errors a fit or a score may end with that are the setting's, not a bug: the search
#: records them and goes on
FIT_ERRORS = (InputError, ArithmeticError, np.linalg.LinAlgError)

Score = str | Callable[[GPDM, list[np.ndarray]], float]


@dataclass(frozen=True)
class Split:
    """A search's data: ``train`` sequences to fit; ``context`` ``(sequence, first held-out
    frame)`` pairs that forecasts run in; held-out segments ``held_out`` (fill); ``every``
    sequence for the final refit."""

    train: tuple[np.ndarray, ...]
    context: tuple[tuple[np.ndarray, int], ...]
    held_out: tuple[np.ndarray, ...]
    every: tuple[np.ndarray, ...]


def split_data(Y, validation) -> Split:
    """`Split` of sequences ``Y``: ``validation`` is a fraction (the last part of every
    sequence is held out) or held-out sequences of their own."""
    Ys = as_sequences(Y, "Y")
    if isinstance(validation, float | int) and not isinstance(validation, bool):
        if not 0 < validation < 1:
            raise InputError(
                f"validation: expected a fraction in (0, 1) held out at the end of each "
                f"sequence, or held-out sequences, got {validation!r}"
            )
        cuts = [len(Yi) - round(validation * len(Yi)) for Yi in Ys]
        if min(cuts) < 3 or any(c == len(Yi) for c, Yi in zip(cuts, Ys)):
            raise InputError(
                f"validation={validation}: the sequences of {min(map(len, Ys))}+ frames leave "
                "fewer than 3 training or no held-out frames; give longer sequences, another "
                "fraction or held-out sequences"
            )
        return Split(
            tuple(Yi[:c] for Yi, c in zip(Ys, cuts)),
            tuple(zip(Ys, cuts)),
            tuple(Yi[c:] for Yi, c in zip(Ys, cuts)),
            tuple(Ys),
        )
    Vs = as_sequences(validation, "validation")
    if Vs[0].shape[1] != Ys[0].shape[1]:
        raise InputError(
            f"validation: expected sequences of {Ys[0].shape[1]} channels as Y, got "
            f"{Vs[0].shape[1]}"
        )
    return Split(tuple(Ys), tuple((V, 0) for V in Vs), tuple(Vs), tuple(Ys) + tuple(Vs))


@dataclass(frozen=True)
class Scoring:
    """Which scores a search computes (the first ranks) and their protocol's numbers."""

    scores: tuple[Score, ...]
    horizon: int = 8
    window: int = 10
    gap: int | None = None
    rate: float | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s if isinstance(s, str) else _function_name(s) for s in self.scores)

    @property
    def columns(self) -> tuple[str, ...]:
        """The record's score columns: the names, ``generation``'s ``near`` and ``pace``."""
        extra = {"generation": ("generation", "near", "pace")}
        return tuple(c for n in self.names for c in extra.get(n, (n,)))

    def gap_for(self, split: Split) -> int:
        """The fill gap: ``gap``, else TPAMI's 31 of 50 frames of the shortest segment."""
        if self.gap is not None:
            return self.gap
        shortest = min(map(len, split.held_out))
        return max(1, min(round(0.62 * shortest), shortest - 2 * FILL_MARGIN))

    def check(self, split: Split) -> None:
        """Errors for a protocol the held-out data cannot carry, before any fit."""
        for name in self.names:
            if name == "forecast":
                for Y, first in split.context:
                    forecast_starts(len(Y), first, self.horizon, self.window)
            if name == "fill":
                for segment in split.held_out:
                    fill_positions(len(segment), self.gap_for(split))


def _function_name(fn) -> str:
    return getattr(fn, "__name__", type(fn).__name__)


def _checked_scoring(
    score, horizon: int, window: int, gap: int | None, rate: float | None = None
) -> Scoring:
    given = (score,) if isinstance(score, str) or callable(score) else tuple(score)
    if not given:
        raise InputError(f"score: expected a score name ({', '.join(SCORES)}) or a function")
    for s in given:
        if isinstance(s, str) and s not in SCORES:
            raise InputError(
                f"score: expected one of {', '.join(SCORES)} or a function (model, held-out "
                f"sequences) -> float, got {s!r}"
            )
        if not isinstance(s, str) and not callable(s):
            raise InputError(f"score: expected a name or a function, got {s!r}")
    gap = None if gap is None else check_count(gap, "gap")
    if rate is not None:
        stride(rate)  # checks it
    return Scoring(given, check_count(horizon, "horizon"), check_count(window, "window"), gap, rate)


def expand_grid(grid: Mapping[str, Sequence] | Sequence[Mapping[str, Sequence]]) -> list[dict]:
    """Every setting of ``grid``: the product of a mapping's value lists, or the products of
    several mappings one after the other (as scikit-learn's ``ParameterGrid``)."""
    parts = [grid] if isinstance(grid, Mapping) else list(grid)
    if not parts or not all(isinstance(p, Mapping) for p in parts):
        raise InputError(
            "grid: expected a mapping of setting names to lists of values, or a list of them, "
            f"got {grid!r}"
        )
    combos = []
    for part in parts:
        names = list(part)
        lists = []
        for name in names:
            values = part[name]
            if isinstance(values, str) or not isinstance(values, Sequence) or not values:
                raise InputError(
                    f"grid {name}: expected a non-empty list of values, got {values!r}"
                )
            lists.append(list(values))
        combos += [dict(zip(names, values)) for values in itertools.product(*lists)]
    return combos


def label(combo: Mapping) -> str:
    """``"latent_dim=3, dynamics=rbf"``."""
    return ", ".join(f"{k}={v}" for k, v in combo.items()) or "(the settings)"


def check_grid(combos: list[dict], base: Mapping, D: int, scoring: Scoring) -> None:
    """Every setting must be one the model takes and the scores apply to: errors name it."""
    known = {f.name for f in fields(Settings)}
    for name in sorted({k for c in combos for k in c} | set(base)):
        if name not in known:
            raise InputError(
                f"grid: unknown setting {name!r}; the settings are {', '.join(sorted(known))}"
            )
    for combo in combos:
        try:
            settings = Settings(**{**base, **combo})
            settings.resolve(D)
        except (InputError, TypeError) as exc:
            raise InputError(f"grid {label(combo)}: {exc}") from None
        named = [n for n in scoring.names if n in SCORES]
        if settings.kernel is None and named:
            raise InputError(
                f"grid {label(combo)}: the score {named[0]!r} needs dynamics, and "
                "dynamics=None is a GPLVM (no dynamics to forecast, fill or generate with); "
                "remove it from the grid or score with a function of your own"
            )


def _scores(model: GPDM, split: Split, scoring: Scoring) -> dict[str, float]:
    out: dict[str, float] = {}
    for score, name in zip(scoring.scores, scoring.names):
        if name == "forecast":
            sq, n = 0.0, 0
            for Y, first in split.context:
                starts = forecast_starts(len(Y), first, scoring.horizon, scoring.window)
                error = forecast_error(model, Y, starts, scoring.horizon, scoring.window)
                sq, n = sq + error**2 * len(starts), n + len(starts)
            out[name] = math.sqrt(sq / n)
        elif name == "fill":
            gap = scoring.gap_for(split)
            errors = [fill_error(model.fill_missing, S, gap) for S in split.held_out]
            out[name] = float(np.mean(errors))
        elif name == "generation":
            runs = [
                generation_measure(model, split.train, X[-model.order :], rate=scoring.rate)
                for X in model.X_
            ]
            out.update({k: float(np.mean([r[k] for r in runs])) for k in runs[0]})
        else:
            out[name] = float(score(model, list(split.held_out)))
    return out


def _one_thread_per_worker() -> None:
    """In a worker process: one XLA thread (read when JAX's backend starts, so it holds in
    a fresh worker) and one BLAS thread (gpdm's default, `gpdm.runtime`)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" not in flags:
        os.environ["XLA_FLAGS"] = (
            f"{flags} --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        ).strip()
    os.environ.setdefault("GPDM_BLAS_THREADS", "1")


def _fit_and_score(
    key: str, combo: dict, base: dict, split: Split, scoring: Scoring, worker: bool
) -> dict:
    """One grid point's record: its values, scores (NaN after a failure), convergence."""
    if worker:
        _one_thread_per_worker()
    start = time.perf_counter()
    record: dict[str, Any] = {"key": key, **combo}
    record.update(dict.fromkeys(scoring.columns, math.nan))
    record.update(converged=False, n_iter=0, error="")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = GPDM(**{**base, **combo}).fit(list(split.train), rate=scoring.rate)
            record.update(converged=bool(model.converged_), n_iter=model.n_iter_)
            record.update(_scores(model, split, scoring))
        except FIT_ERRORS as exc:
            record["error"] = " ".join(f"{type(exc).__name__}: {exc}".split())
    record.update(warnings=len(caught), seconds=time.perf_counter() - start)
    return record


# ----------------------------------------------------------------- engines


@contextlib.contextmanager
def engine(n_jobs: int = 1, scheduler=None) -> Iterator[bool]:
    """joblib's backend for the fits: local processes, or the ``scheduler``'s cluster.
    Yields whether the fits run in other processes."""
    import joblib

    if scheduler is None:
        if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0:
            raise InputError(f"n_jobs: expected a number of processes (-1 = all), got {n_jobs!r}")
        with warnings.catch_warnings():
            # loky replaces a worker whose memory grew by 300 MB (JAX's compiled functions,
            # one set per kernel shape) and warns; the fits are unaffected
            warnings.filterwarnings("ignore", "A worker stopped while some jobs", UserWarning)
            with joblib.parallel_config(backend="loky", n_jobs=n_jobs, inner_max_num_threads=1):
                yield n_jobs != 1
        return
    if scheduler == "ray":
        try:
            from ray.util.joblib import register_ray
        except ImportError:
            raise InputError("scheduler='ray': Ray is not installed (pip install ray)") from None
        register_ray()
        with joblib.parallel_config(backend="ray"):
            yield True
        return
    with _dask_client(scheduler):
        with joblib.parallel_config(backend="dask"):
            yield True


@contextlib.contextmanager
def _dask_client(scheduler) -> Iterator[Any]:
    """The given ``distributed.Client``, or one connected to the address (closed after)."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError(
            f"scheduler={scheduler!r}: a Dask cluster needs the distributed package: "
            'pip install "gpdm[dask]"'
        ) from None
    if isinstance(scheduler, Client):
        yield scheduler
        return
    if not isinstance(scheduler, str):
        raise InputError(
            "scheduler: expected a distributed.Client, a scheduler address such as "
            f"'tcp://host:8786' or 'ray', got {scheduler!r}"
        )
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(
            f"scheduler {scheduler!r}: no Dask scheduler answered within {CONNECT_TIMEOUT:g} s "
            f"({' '.join(str(exc).split()) or type(exc).__name__}); check the address and that "
            "'dask scheduler' runs there"
        ) from None
    try:
        yield client
    finally:
        client.close()


def _run(tasks: list, worker: bool, done: Callable[[Any], None]) -> None:
    """Run ``tasks`` (``(function, args)``) through the current joblib backend; ``done`` gets
    each result as it arrives."""
    import joblib

    calls = (joblib.delayed(fn)(*args, worker) for fn, args in tasks)
    for result in joblib.Parallel(return_as="generator_unordered")(calls):
        done(result)


# ----------------------------------------------------------------- resume file


def _fingerprint(split: Split, base: Mapping, scoring: Scoring) -> str:
    digest = hashlib.sha256()
    for part in (split.train, split.held_out, tuple(Y for Y, _ in split.context)):
        for Y in part:
            digest.update(repr(Y.shape).encode())
            digest.update(np.ascontiguousarray(Y).tobytes())
    digest.update(repr([first for _, first in split.context]).encode())
    digest.update(json.dumps(Settings(**base).to_json(), sort_keys=True).encode())
    config = (scoring.names, scoring.horizon, scoring.window, scoring.gap)
    digest.update(repr(config).encode())
    return digest.hexdigest()


def combo_key(combo: Mapping) -> str:
    """The resume file's name of a grid point: its values as canonical JSON."""
    return json.dumps(Settings(**combo).to_json(), sort_keys=True)


class ResumeFile:
    """A search's results as JSON lines: a header line, then one record per finished fit."""

    def __init__(self, path: str | os.PathLike, fingerprint: str):
        self.path, self.fingerprint = Path(path), fingerprint

    def load(self) -> dict[str, dict]:
        """The records already there by key; creates the file (header only) if missing. A
        last line cut short (a crash while it was written) is dropped."""
        if not self.path.exists():
            atomic_write(self.path, self._header() + "\n")
            return {}
        try:
            text = self.path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{self.path}: cannot read the resume file ({exc})") from None
        lines = text.split("\n")
        complete, cut = lines[:-1], lines[-1]  # a whole file ends with a newline
        try:
            header = json.loads(complete[0]) if complete else None
        except json.JSONDecodeError:
            header = None
        if not isinstance(header, dict) or header.get("gpdm_search") != RESUME_FORMAT:
            raise InputError(
                f"{self.path}: not a gpdm search resume file (format {RESUME_FORMAT}); give "
                "another path, or remove the file to start the search again"
            )
        if header.get("data") != self.fingerprint:
            raise InputError(
                f"{self.path}: its results are of a search with other data, held-out split, "
                "scores or common settings; give another path, or remove the file to start "
                "again"
            )
        records = {}
        for number, line in enumerate(complete[1:], start=2):
            try:
                record = json.loads(line)
                records[record["key"]] = record
            except (json.JSONDecodeError, KeyError, TypeError):
                raise InputError(
                    f"{self.path}, line {number}: not a search record; give another path, or "
                    "remove the file to start the search again"
                ) from None
        if cut:  # rewrite without the cut line, so that appending starts on a line of its own
            atomic_write(self.path, "\n".join(complete) + "\n")
        return records

    def append(self, record: dict) -> None:
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def _header(self) -> str:
        return json.dumps({"gpdm_search": RESUME_FORMAT, "data": self.fingerprint})


# ----------------------------------------------------------------- results


@dataclass
class SearchResult:
    """The outcome of `search`.

    Attributes:
        records: one dict per grid point, in grid order: its settings, its scores (NaN where
            the fit failed, ``error`` then says why), ``converged``, ``n_iter``, the number
            of ``warnings`` and ``seconds``.
        score: the name of the score that ranks (the first given).
        names: the grid's setting names.
        best: the best grid point's settings, or None when every fit failed.
        model: the best setting refitted on all the data (training and held-out), or None.
    """

    records: list[dict]
    score: str
    names: tuple[str, ...]
    best: dict | None
    model: GPDM | None

    @property
    def columns(self) -> list[str]:
        """Table columns: the settings, the scores, then the fit's facts."""
        rest = [k for r in self.records for k in r if k not in self.names and k != "key"]
        return [*self.names, *dict.fromkeys(rest)]

    def table(self):
        """The records as a pandas DataFrame when pandas is installed, else the list."""
        try:
            import pandas
        except ImportError:
            return [{k: r.get(k) for k in self.columns} for r in self.records]
        return pandas.DataFrame(self.records, columns=self.columns)

    def to_csv(self) -> str:
        out = io.StringIO()
        writer = csv.DictWriter(out, self.columns, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        writer.writerows(self.records)
        return out.getvalue()

    def to_markdown(self) -> str:
        """A Markdown table, best first (failed fits last); the ranking score in bold."""
        columns = self.columns
        ranked = sorted(self.records, key=lambda r: _rank(r, self.score))
        lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
        for r in ranked:
            cells = [_cell(r[c]) if c in r else "" for c in columns]  # another grid's
            i = columns.index(self.score)
            cells[i] = f"**{cells[i]}**" if r is ranked[0] and self.best else cells[i]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines) + "\n"


def _cell(value) -> str:
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.4g}"
    return str(value).replace("|", "/")


def _rank(record: dict, score: str) -> tuple[bool, float]:
    value = record.get(score, math.nan)
    finite = isinstance(value, int | float) and math.isfinite(value)
    return (not finite, value if finite else 0.0)


# ----------------------------------------------------------------- the front doors


def search(
    Y,
    grid: Mapping[str, Sequence] | Sequence[Mapping[str, Sequence]],
    *,
    validation=0.25,
    score: Score | Sequence[Score] = "forecast",
    horizon: int = 8,
    window: int = 10,
    gap: int | None = None,
    rate: float | None = None,
    settings: Mapping | None = None,
    n_jobs: int = 1,
    scheduler=None,
    resume: str | os.PathLike | None = None,
    refit: bool = True,
    progress: bool = False,
) -> SearchResult:
    """Fit every setting of ``grid`` on ``Y`` and score it on held-out data.

    Args:
        Y: training poses ``(T, D)`` or a list of sequences.
        grid: setting names (any `gpdm.GPDM` constructor setting) to lists of values, e.g.
            ``{"latent_dim": [2, 3], "dynamics": ["rbf", "linear+rbf"]}``, or a list of
            such mappings (each expanded on its own).
        validation: the fraction of each sequence held out at its end (forecasts then see
            the frames before), or held-out sequences ``(T, D)`` of their own.
        score: ``"forecast"`` (RMS error of the pose ``horizon`` frames ahead, from windows
            of ``window`` frames), ``"fill"`` (gaps of ``gap`` frames, default 62% of the
            shortest held-out segment, at up to 12 places), ``"generation"`` (1000 steps of
            mean-prediction from each training sequence's end, the last 500 scored by
            `gpdm.scores.near_and_pace`: ``max(near/2, |ln pace| / ln(4/3))``, at most 1 when
            good), a function ``(model, held-out sequences) -> float``, or a list of them:
            all are computed, the first ranks (lower is better).
        rate: the data's frames per second, for ``"generation"``'s pace over 0.1 s (None:
            `gpdm.scores.DEFAULT_RATE`).
        settings: settings common to every grid point (e.g. ``{"max_iter": 300}``); the
            grid's values replace them.
        n_jobs: local worker processes (1 = this process, -1 = one per core).
        scheduler: a Dask ``distributed.Client``, its address, or ``"ray"``; then the fits
            run there and ``n_jobs`` is not used.
        resume: a file that keeps the results as they finish; a search run again with it
            fits only the settings not yet in it.
        refit: refit the best setting on all the data (training and held-out).
        progress: a progress bar over the fits on stderr.

    Returns:
        A `SearchResult`. Every setting is checked before any fit starts: an unknown name,
        a value the model rejects or a score that does not apply is an `InputError`.
    """
    split = split_data(Y, validation)
    scoring = _checked_scoring(score, horizon, window, gap, rate)
    base = dict(settings or {})
    combos = expand_grid(grid)
    check_grid(combos, base, split.train[0].shape[1], scoring)
    scoring.check(split)
    keys = [combo_key({**base, **c}) for c in combos]
    if len(set(keys)) < len(keys):
        twice = next(c for c, k in zip(combos, keys) if keys.count(k) > 1)
        raise InputError(f"grid: the setting {label(twice)} appears more than once")
    store = None if resume is None else ResumeFile(resume, _fingerprint(split, base, scoring))
    records = {} if store is None else store.load()
    todo = [(k, c) for k, c in zip(keys, combos) if k not in records]
    name = scoring.names[0]
    bar = ProgressBar(len(todo), "gpdm search", quantity=f"best {name}", early_stop=False)

    def finished(record: dict) -> None:
        if record["key"] in records:  # a retried fit that had already come back
            return
        records[record["key"]] = record
        if store is not None:
            store.append(record)
        if progress:
            scored = [r[name] for r in records.values() if math.isfinite(r[name])]
            bar(len(records) - (len(combos) - len(todo)), min(scored) if scored else math.nan)

    try:
        if todo:
            with engine(n_jobs, scheduler) as worker:
                tasks = [(_fit_and_score, (k, c, base, split, scoring)) for k, c in todo]
                _run(tasks, worker, finished)
    finally:
        if progress:
            bar.close()
    ordered = [{**records[k], **c} for k, c in zip(keys, combos)]
    finite = [r for r in ordered if math.isfinite(r[name])]
    best = None
    if finite:
        winner = min(finite, key=lambda r: r[name])
        best = {k: winner[k] for k in combos[ordered.index(winner)]}
    model = None
    if refit and best is not None:
        model = GPDM(**{**base, **best}).fit(list(split.every), rate=scoring.rate)
    names = tuple(dict.fromkeys(k for c in combos for k in c))
    return SearchResult(ordered, name, names, best, model)


def fit_each(
    Ys: Sequence,
    settings: Mapping | None = None,
    *,
    n_jobs: int = 1,
    scheduler=None,
    done: Callable[[int, GPDM], None] | None = None,
    rate: float | None = None,
) -> list[GPDM]:
    """One model per sequence of ``Ys``, all with ``settings``, fitted in parallel as
    `search`'s fits are; ``done(i, model)`` is called as each one finishes. ``rate``: the
    sequences' frames per second, for the fits' dynamics choice (`GPDM.fit`)."""
    sequences = [as_sequences(Y, f"Ys[{i}]")[0] for i, Y in enumerate(Ys)]
    base = dict(settings or {})
    try:
        Settings(**base)
    except TypeError as exc:
        raise InputError(f"settings: {exc}") from None
    models: dict[int, GPDM] = {}

    def finished(result) -> None:
        i, model = result
        models[i] = model
        if done is not None:
            done(i, model)

    with engine(n_jobs, scheduler) as worker:
        tasks = [(_indexed_fit, (i, Y, base, rate)) for i, Y in enumerate(sequences)]
        _run(tasks, worker, finished)
    return [models[i] for i in range(len(sequences))]


def _indexed_fit(
    i: int, Y: np.ndarray, settings: dict, rate: float | None, worker: bool
) -> tuple[int, GPDM]:
    if worker:
        _one_thread_per_worker()
    return i, GPDM(**settings).fit(Y, rate=rate)
