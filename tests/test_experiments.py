"""The paper-reproduction experiments' shared measures and the results page they build."""

from __future__ import annotations

import difflib
import re
import sys
from pathlib import Path

import numpy as np
import pytest

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
sys.path.insert(0, str(EXPERIMENTS))

import common  # noqa: E402
import run_all  # noqa: E402


def test_smoothness_counts_the_jump_in_a_circle():
    t = np.linspace(0, 2 * np.pi, 101)[:-1]
    X = np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    assert common.spread(X) == pytest.approx(1.0)
    smooth = common.smoothness(X)
    step = 2 * np.sin(np.pi / 100)  # chord of 1/100 of the unit circle
    assert smooth["step_over_spread"] == pytest.approx(step)
    assert smooth["large_jumps"] == 0 and smooth["max_over_median"] == pytest.approx(1.0)
    jumped = X.copy()
    jumped[50:] = np.roll(X, 25, axis=0)[50:]  # the second half starts a quarter turn on
    rough = common.smoothness(jumped)
    assert rough["large_jumps"] == 1 and rough["max_over_median"] > 20


def test_nearest_distances_against_a_loop():
    rng = np.random.default_rng(0)
    P, X = rng.standard_normal((7, 3)), rng.standard_normal((11, 3))
    naive = [min(np.linalg.norm(p - x) for x in X) for p in P]
    np.testing.assert_allclose(common.nearest_distances(P, X), naive, rtol=1e-12)


def test_results_page_is_built_from_the_committed_numbers():
    """docs/results.md is exactly what run_all makes of docs/results/*.json."""
    page = (common.ROOT / "docs" / "results.md").read_text()
    numbers = run_all.load_all()
    assert set(numbers) == {name for _, name in run_all.EXPERIMENTS}
    assert run_all.page(numbers) == page
    for name in ("forecast", "forecast_joint"):  # the experiment compared with the table quoted
        assert numbers[name]["paper"] == run_all.PAPER["forecast"]
    for script, _ in run_all.EXPERIMENTS:
        assert (EXPERIMENTS / script.split()[0]).exists()
    for name in ("fig2_walk", "fig2_learned_alpha", "fig3", "fig4_missing", "tpami"):
        assert f"results/{name}.png" in page and (common.OUT / f"{name}.png").exists()


DIGIT = re.compile(r"[0-9]")
#: a number, else a word (which may hold digits: ``fig2_walk``, ``nips62``), else a character
TOKEN = re.compile(r"[0-9]+(?:\.[0-9]+)?(?:e[-+]?[0-9]+)?(?!\w)|\w+|\S")
#: what cites the papers rather than quoting a number: §3.3, Fig. 2, Eq. 15, Table 1
REFERENCE = re.compile(r"(?:§|Fig\. |Eq\. |Table )[0-9]+(?:\.[0-9]+)?")


def perturbed(value, k: int):
    """``value`` with every number changed, keeping the order of positive numbers but not their
    ratios: a float x to x**k + 1, an int n to n**k + 1000 (clear of the small counts that
    lists' lengths give); and every list k - 1 elements longer (its last repeated), so that
    counts of sequences change too."""
    if isinstance(value, dict):
        return {key: perturbed(v, k) for key, v in value.items()}
    if isinstance(value, list):
        items = [perturbed(v, k) for v in value]
        return items + items[-1:] * (k - 1)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return value
    return value**k + (1000 if isinstance(value, int) else 1)


def texts(value) -> set[str]:
    """The keys and strings in ``value`` that hold a digit (trial names, gaps, quoted claims)."""
    if isinstance(value, dict):
        return {k for k in value if DIGIT.search(k)} | set().union(*map(texts, value.values()))
    if isinstance(value, list | tuple):
        return set().union(*map(texts, value))
    return {value} if isinstance(value, str) and DIGIT.search(value) else set()


def tokens(page: str, strings: set[str]) -> list[str]:
    """The page's tokens, with the JSON's strings and the references to the papers masked."""
    for text in sorted(strings, key=len, reverse=True):
        page = page.replace(text, " STRING ")
    return TOKEN.findall(REFERENCE.sub(" REFERENCE ", page))


def surviving(original: str, changed: str, strings: set[str]) -> dict[int, str]:
    """The numbers of ``original`` that ``changed`` repeats in the same place: ``{index of the
    token: the token in context}``."""
    a, b = tokens(original, strings), tokens(changed, strings)
    matcher = difflib.SequenceMatcher(None, a, b, autojunk=False)
    return {
        i: " ".join(a[max(0, i - 6) : i + 3])
        for block in matcher.get_matching_blocks()
        for i in range(block.a, block.a + block.size)
        if DIGIT.match(a[i])
    }


def test_every_number_on_the_results_page_comes_from_the_numbers(monkeypatch):
    """With every number in the JSON files and in run_all.PAPER changed, every section of the
    page changes and no number of it stays where it was: a number typed into the prose would.
    Two different changes, so that a number that happens to reappear in one does not count."""
    numbers, paper = run_all.load_all(), run_all.PAPER
    original, strings = run_all.page(numbers), texts(numbers) | texts(paper)
    sections = original.split("\n## ")
    survivors = None
    for k in (2, 3):
        monkeypatch.setattr(run_all, "PAPER", perturbed(paper, k))
        changed = run_all.page(perturbed(numbers, k))
        new_sections = changed.split("\n## ")
        assert len(new_sections) == len(sections)
        for old, new in zip(sections, new_sections, strict=True):
            assert old != new, old.splitlines()[0]
        found = surviving(original, changed, strings)
        survivors = found if survivors is None else {i: found[i] for i in survivors.keys() & found}
    assert list(survivors.values()) == []
    typed = "In one run 25.77 s."  # how the check sees a number typed into the prose
    found = surviving(original + typed, changed + typed, strings)
    assert any("25.77" in context for context in found.values())
