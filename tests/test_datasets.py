"""CMU access (local folder, cache, download from a local HTTP server) and the cache location."""

import hashlib
import http.server
import threading
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from gpdm import datasets
from gpdm.mocap import load_amc

DATA = Path(__file__).parent / "data"


@pytest.fixture
def server(tmp_path):
    """An HTTP server on 127.0.0.1 serving ``tmp_path/www`` laid out like the CMU site."""
    root = tmp_path / "www"
    (root / "99").mkdir(parents=True)
    (root / "99" / "99.asf").write_bytes((DATA / "tiny.asf").read_bytes())
    (root / "99" / "99_01.amc").write_bytes((DATA / "tiny.amc").read_bytes())
    handler = partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    handler.log_message = lambda *args: None
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_port}", root
    httpd.shutdown()
    httpd.server_close()


def test_reads_from_the_data_dir(cmu, tmp_path):
    m = datasets.cmu("07_01", data_dir=cmu, cache_dir=tmp_path, download=False)
    assert m.frames.shape == (316, 62) and m.fps == 120.0
    assert not (tmp_path / "cmu").exists()


def test_a_list_of_trials_in_one_call(cmu, tmp_path):
    walks = datasets.cmu(["07_01", "07_02"], data_dir=cmu, cache_dir=tmp_path, download=False)
    assert [len(m) for m in walks] == [316, 329]
    one = datasets.cmu("07_02", data_dir=cmu, download=False)
    np.testing.assert_array_equal(walks[1].frames, one.frames)
    with pytest.raises(datasets.InputError, match="expected a CMU trial name like"):
        datasets.cmu(["07_01", "walk"], data_dir=cmu, download=False)  # checked before reading
    with pytest.raises(datasets.InputError, match="non-empty list"):
        datasets.cmu([], data_dir=cmu, download=False)


def test_gpdm_cmu_dir_env(cmu, tmp_path, monkeypatch):
    monkeypatch.setenv("GPDM_CMU_DIR", str(cmu))
    assert len(datasets.cmu("64_01", cache_dir=tmp_path, download=False)) == 448


def test_downloads_caches_and_reuses(server, tmp_path, monkeypatch, capsys):
    url, _ = server
    monkeypatch.delenv("GPDM_CMU_DIR", raising=False)
    m = datasets.cmu("99_01", cache_dir=tmp_path / "cache", base_url=url)
    np.testing.assert_array_equal(m.frames, load_amc(DATA / "tiny.asf", DATA / "tiny.amc").frames)
    cached = tmp_path / "cache" / "cmu" / "99"
    assert sorted(p.name for p in cached.iterdir()) == ["99.asf", "99_01.amc"]  # no temp files
    err = capsys.readouterr().err
    assert "downloading 99_01.amc" in err and "100%" in err
    again = datasets.cmu("99_01", cache_dir=tmp_path / "cache", base_url="http://127.0.0.1:9")
    np.testing.assert_array_equal(again.frames, m.frames)  # from the cache, no network


def test_checksum_mismatch_leaves_nothing(server, tmp_path, monkeypatch):
    url, root = server
    good = hashlib.sha256((root / "99" / "99_01.amc").read_bytes()).hexdigest()
    monkeypatch.setitem(datasets._SHA256, "99_01.amc", good)
    monkeypatch.setitem(datasets._SHA256, "99.asf", "0" * 64)
    with pytest.raises(datasets.DownloadError, match=r"checksum mismatch.*99.asf"):
        datasets.cmu("99_01", cache_dir=tmp_path / "c", base_url=url, progress=False)
    assert list((tmp_path / "c" / "cmu" / "99").iterdir()) == []


def test_offline_and_missing_errors(server, tmp_path, monkeypatch):
    url, _ = server
    monkeypatch.delenv("GPDM_CMU_DIR", raising=False)
    with pytest.raises(datasets.DownloadError, match=r"could not download .*Are you offline"):
        datasets.cmu("07_01", cache_dir=tmp_path, base_url="http://127.0.0.1:9", progress=False)
    with pytest.raises(datasets.DownloadError, match=r"HTTP 404.*trial name"):
        datasets.cmu("98_01", cache_dir=tmp_path, base_url=url, progress=False)
    with pytest.raises(FileNotFoundError, match=r"download=True or set GPDM_CMU_DIR"):
        datasets.cmu("07_01", cache_dir=tmp_path, download=False)
    with pytest.raises(ValueError, match=r"like '07_01'"):
        datasets.cmu("walk")


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setattr(datasets.sys, "platform", "linux")
    monkeypatch.delenv("GPDM_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert datasets.default_cache_dir() == tmp_path / "xdg" / "gpdm"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert datasets.default_cache_dir() == Path.home() / ".cache" / "gpdm"
    monkeypatch.setenv("GPDM_CACHE_DIR", str(tmp_path / "mine"))
    assert datasets.default_cache_dir() == tmp_path / "mine"


def test_known_trials_and_checksums(cmu):
    assert {f"07_{k:02d}" for k in range(1, 13)} <= set(datasets.KNOWN_TRIALS)
    assert {f"64_{k:02d}" for k in range(1, 11)} <= set(datasets.KNOWN_TRIALS)
    assert datasets.KNOWN_TRIALS["07_05"] == "slow walk"
    assert datasets.KNOWN_TRIALS["64_03"] == "golf swing"
    for name, digest in datasets._SHA256.items():
        path = cmu / name.split("_")[0].split(".")[0] / name
        if path.is_file():
            # the shared copies are the originals, some with CRLF line ends turned into LF
            data = path.read_bytes()
            crlf = data.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")
            digests = {hashlib.sha256(data).hexdigest(), hashlib.sha256(crlf).hexdigest()}
            assert digest in digests, name


def test_synthetic_walk_is_exported():
    assert datasets.synthetic_walk(10).frames.shape == (10, 62)
