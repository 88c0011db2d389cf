"""Datasets: CMU motion capture trials (local folder, user cache, or download) and a synthetic walk.

`cmu` looks for ``{subject}/{subject}.asf`` and ``{subject}/{trial}.amc`` in, in turn, the
``data_dir`` argument or ``$GPDM_CMU_DIR``, then the cache (``cache_dir`` argument,
``$GPDM_CACHE_DIR``, else the platform's user cache: ``$XDG_CACHE_HOME/gpdm`` or
``~/.cache/gpdm``; ``~/Library/Caches/gpdm`` on macOS; ``%LOCALAPPDATA%\\gpdm`` on Windows,
each with a ``cmu`` folder). Missing files are downloaded from the CMU site into the cache,
with a progress bar, verified against the known SHA-256 where there is one.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from .atomic import atomic_path
from .errors import InputError
from .mocap import Motion, load_amc
from .mocap.walker import synthetic_walk

__all__ = [
    "CMU_BASE_URL",
    "KNOWN_TRIALS",
    "DownloadError",
    "cmu",
    "default_cache_dir",
    "synthetic_walk",
]

CMU_BASE_URL = "http://mocap.cs.cmu.edu/subjects"


KNOWN_TRIALS: dict[str, str] = {
    **{f"07_{k:02d}": "walk" for k in range(1, 13)},
    "07_04": "slow walk",
    "07_05": "slow walk",
    "07_12": "brisk walk",
    **{f"64_{k:02d}": "golf swing" for k in range(1, 11)},
    "16_15": "walk",
    "35_01": "walk",
    "35_24": "run/jog",
}
"""Trial -> description, from the CMU index (B. Hahne, 2008)."""

_SHA256 = {
    "07.asf": "c29414591d76a34885bff0b04a2666bf9659f869751a2549591c55277cf95b04",
    "07_01.amc": "97cdb8296c5a9a37a2eaca7ce214b9dbaef49016f7e28c22c5b74688fcd8e0e3",
    "07_02.amc": "8cd7cbba57ed6675dd647c9427ba6f7b676d514c4e7e4ad6d27c7d10a665df68",
    "07_05.amc": "edbdaec9b02746908e03efa6db9e65e0eece6659296f4602edb818135e4f6eaa",
    "07_09.amc": "bf88877c6536b3be688b3ca86c1caffeb91162ccd3fbde56e7ef1c73ab149196",
    "07_10.amc": "523d0dd6d58c66eb9ba301193cbbcb6f4bf006f196f7edffde83d1965f0902fc",
    "07_11.amc": "7c6245129270f6f378745f41631ba6dcdc45969d3c05e1e7386c4dc534457c24",
    "16.asf": "2323f876564610f84bfbec9b90b8ebffb57515673b7f4a45b0fb0849af465bdb",
    "16_15.amc": "0873a7753a04c34de2a94dc768b61ef4ed8395f0bd351c2019864b16883b0f89",
    "35.asf": "2a8e2eda3c0d7d828566b2a9a8ab36b2b8b3864110574e8b73c8f069fded416c",
    "35_01.amc": "0743f4ea48e7e199cd56b2810b5ce81f8ede08d32ff79aa4e363c44cc4fe33aa",
    "35_24.amc": "29059fb2c15493983e4dccdf45453a495fb567dd28ff36cc1a0dbc02ad409445",
    "64.asf": "931aa1defb080cb8487817b92138cfc042d6bb5c2e84aecc7da0da3af20cd585",
    "64_01.amc": "ef1380e6ba40e97ad2b6aa9e1def83767d24f8e2b02d2d59049ad829c19ee23f",
    "64_02.amc": "cddcd98c0dde69cf22ec412ff15f9bde8a77168fb605ff32869778e3b8b2785d",
    "64_03.amc": "4ed45f30af228cc9a99a2b890fd8babfa1ce7730494ff6ecb5d414d8f365b366",
    "64_04.amc": "aa60487c42171358d3e2edf88062f7f3f0156502fd9d9f36c0959c8426467a04",
    "64_05.amc": "14c0fab8ecaf19229852ee97ec62c8437aee726a639f718882f2da6a5c7f2beb",
    "64_06.amc": "3b3025fc9cf96e69981f3d469eff7b9ad0059d2d7874965bdffbacf208aa0d2f",
    "64_07.amc": "fd1cca4dec308cfe200dedb6f26db9dc330729f2912a83b4c3ceec6e34c1296f",
    "64_08.amc": "d815e1815bc3d845acde7ca325cbb620eb959efabfa524bacce1ea48034cfc01",
    "64_09.amc": "1610ddacf457582c12bef00accc18a926497c7e0e6210cdbfedf5b3d60c5ce17",
    "64_10.amc": "2a1e5988512b3f832946c12636f741fb691f79ee2cce48f67b42bf13121ca058",
}
"""SHA-256 of the CMU originals (``../shared/data/cmu-mocap/README.md``)."""


class DownloadError(OSError):
    """A CMU file could not be fetched, or its checksum did not match."""


def default_cache_dir() -> Path:
    """``$GPDM_CACHE_DIR``, else the platform's user cache folder for gpdm."""
    if os.environ.get("GPDM_CACHE_DIR"):
        return Path(os.environ["GPDM_CACHE_DIR"])
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "gpdm"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "gpdm"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "gpdm"


def _progress(name: str, done: int, total: int | None) -> None:
    if total:
        filled = 30 * done // total
        bar = f"[{'#' * filled}{'.' * (30 - filled)}] {100 * done // total:3d}%"
    else:
        bar = f"{done // 1024} KiB"
    print(f"\rdownloading {name} {bar}", end="", file=sys.stderr, flush=True)


def _fetch(url: str, out, name: str, progress: bool) -> str:
    """Stream ``url`` into the binary file ``out``; the SHA-256 hex digest of what came."""
    import urllib.error  # on first use, as the rest of the network stack
    import urllib.request

    digest = hashlib.sha256()
    try:
        with urllib.request.urlopen(url, timeout=30) as response:
            total = int(response.headers.get("Content-Length") or 0) or None
            done = 0
            while chunk := response.read(1 << 16):
                out.write(chunk)
                digest.update(chunk)
                done += len(chunk)
                if progress:
                    _progress(name, done, total)
    except urllib.error.HTTPError as err:
        raise DownloadError(
            f"could not download {url}: HTTP {err.code} {err.reason}. Is the trial name right? "
            f"Known trials: gpdm.datasets.KNOWN_TRIALS"
        ) from None
    except (urllib.error.URLError, OSError) as err:
        raise DownloadError(
            f"could not download {url} ({getattr(err, 'reason', err)}). Are you offline? Put "
            "the CMU files in a folder and set GPDM_CMU_DIR, or copy them to the gpdm cache"
        ) from None
    finally:
        if progress:
            print(file=sys.stderr)
    return digest.hexdigest()


def _download(url: str, target: Path, sha256: str | None, progress: bool) -> None:
    """Fetch ``url`` into ``target`` via a temporary file, checking ``sha256`` if given."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as out:
            got = _fetch(url, out, target.name, progress)
        if sha256 is not None and got != sha256:
            raise DownloadError(
                f"checksum mismatch for {url}: expected SHA-256 {sha256}, got {got}. The "
                f"download may be corrupt; try again, or put a verified copy in {target.parent}"
            )


def _parse_trial(trial: str) -> tuple[str, str]:
    match = re.fullmatch(r"(\d{2,3})_(\d{2})", trial) if isinstance(trial, str) else None
    if not match:
        raise InputError(f"expected a CMU trial name like '07_01' (subject_trial), got {trial!r}")
    return match.group(1), trial


def cmu(
    trial: str | Sequence[str],
    *,
    data_dir: str | Path | None = None,
    cache_dir: str | Path | None = None,
    download: bool = True,
    base_url: str = CMU_BASE_URL,
    progress: bool = True,
) -> Motion | list[Motion]:
    """The CMU trial ``trial`` (e.g. ``"07_01"``) as a `Motion` at 120 Hz with its skeleton;
    for a list of trials (e.g. ``[f"35_{k:02d}" for k in range(1, 27)]``), the list of them.

    Looks in ``data_dir`` (default ``$GPDM_CMU_DIR``), then in ``cache_dir/cmu`` (default
    `default_cache_dir`); with ``download`` fetches the missing files from ``base_url``
    (``{base_url}/{subject}/{trial}.amc`` and ``.../{subject}.asf``) into the cache. A list
    is checked whole (every name) before anything is read or fetched.
    """
    if not isinstance(trial, str):
        trials = list(trial)
        if not trials:
            raise InputError("expected a CMU trial name or a non-empty list of them, got []")
        for t in trials:
            _parse_trial(t)
        options = dict(data_dir=data_dir, cache_dir=cache_dir, download=download)
        return [cmu(t, **options, base_url=base_url, progress=progress) for t in trials]
    subject, trial = _parse_trial(trial)
    names = (f"{subject}.asf", f"{trial}.amc")
    data_dir = data_dir if data_dir is not None else os.environ.get("GPDM_CMU_DIR")
    cache = Path(cache_dir if cache_dir is not None else default_cache_dir()) / "cmu"
    folders = ([Path(data_dir)] if data_dir else []) + [cache]
    for folder in folders:
        paths = [folder / subject / n for n in names]
        if all(p.is_file() for p in paths):
            return load_amc(*paths)
    if not download:
        raise FileNotFoundError(
            f"CMU trial {trial} not found in {[str(f) for f in folders]}; expected "
            f"{subject}/{names[0]} and {subject}/{names[1]}. Pass download=True or set "
            "GPDM_CMU_DIR."
        )
    paths = [cache / subject / n for n in names]
    for name, path in zip(names, paths, strict=True):
        if not path.is_file():
            _download(f"{base_url.rstrip('/')}/{subject}/{name}", path, _SHA256.get(name), progress)
    return load_amc(*paths)
