"""A lesson's text quotes only numbers that the lesson prints (or sets up itself).

Every number in a lesson's markdown must be one of:

1. **printed**: some output of the executed lesson (the student's run) shows it,
   at the precision the text quotes it (text "1.17" matches a printed 1.1734; "61 %" matches a
   printed 0.61 or 61.2 %; "1,879" matches 1879.4);
2. **set up** by the lesson: it appears as a literal in the lesson's code (``n_particles=200``,
   ``circuit(150, 40)``), so the text restates a choice rather than a result;
3. **structural**: the lesson's number in its title, exercise and list numbers ("**2.", "1. **move**"),
   shapes and dimensions ("2×2", "2-D", "(N, M, 2)"), years, "FastSLAM 1.0 / 2.0", "lesson 4";
4. on the short list ``ALLOWED`` below, each with the reason it needs no printed output
   (an input of the seed document, a hand calculation in the text, a textbook fact).

A sentence that quotes a result its cells do not print fails here, naming the lesson, the
number and the sentence. The rule is strongest for decimals and distinctive numbers ("1.17",
"61 %", "1,879"); a small integer is easily backed by coincidence (some other printed 3),
and a claim made in words ("the steepest", "more than a third") needs a claims test.
"""
from __future__ import annotations

import re

import jupytext
import pytest

from lesson_runs import LESSONS, executed, outputs

# Lesson 5's sentences are the variational helper's part of issue 15 (item 3): its list
# lands with that branch. Remove this entry once lessons/05_seed.py passes.
PENDING: set[str] = set()

# (lesson stem, number as written, why the lesson need not print it)
ALLOWED = {
    ("03_ekf", "1.3"): "the length of circuit(85, 30) in laps (its heading turns 1.27 times round), a set-up",
    ("03_ekf", "20"): "a hand calculation: a landmark 20 m away, times 0.1 rad",
    ("04_particles", "500"): "a benchmark's map size (benchmarks/bench_fastslam.py measures it, not the lesson)",
    ("06_filtering_vs_smoothing", "30"): "an example step of the explanation (any past step would do)",
    ("05_seed", "64"): "Adam's smallest learning rate, 1/64 of the first: a setting of the estimator (its default)",
    ("05_seed", "450,000"): "the printed -451,829 of the same sentence, rounded",
    ("05_seed", "270"): "the printed gap (271) rounded; tests/lessons/test_lesson05_claims.py checks it lies in 265..275",
    ("05_seed", "68"): "the 1-sigma coverage of a Gaussian, a textbook fact the coverage figure is read against",
    ("05_seed", "95"): "the 2-sigma coverage of a Gaussian, a textbook fact the coverage figure is read against",
    ("08_real_data", "1.4826"): "a textbook constant: 1 / Phi^-1(3/4), the MAD of a unit Gaussian (the exercise's)",
}

_NUMBER = re.compile(r"(?<![\w.,])[-−]?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:\s?%)?(?![\w])")
_STRUCTURAL = [
    re.compile(p) for p in (
        r"^#+\s*Lesson\s+(\d+)",               # the title
        r"\*\*(\d+)\.",                        # an exercise heading: **1. The car step.**
        r"^\s*(\d+)\.\s",                      # a numbered list
        r"(\d+)\s*[×x]\s*(\d+)",               # 2×2, 3 x 3
        r"(\d+)-D\b",                          # 2-D
        r"\((?:N|T|M|K)(?:,\s*(?:N|T|M|K|\d+))*,\s*(\d+)(?:,\s*(\d+))?\)",  # array shapes (N, M, 2, 2)
        r"\b((?:19|20)\d\d)\b",                # years
        r"FastSLAM\s+(\d\.\d)",                # FastSLAM 1.0 and 2.0
        r"[Ll]essons?\s+(\d)(?:\s*(?:and|,|to)\s*(\d))?",  # lesson 4, lessons 5 and 6
    )
]


def _prose(markdown: str) -> str:
    """The markdown without maths, code, link targets and HTML attributes: only what a reader reads as text."""
    text = re.sub(r"\$\$.*?\$\$", " ", markdown, flags=re.S)
    text = re.sub(r"\$[^$\n]*\$", " ", text)
    text = re.sub(r"```.*?```", " ", text, flags=re.S)
    text = re.sub(r"`[^`]*`", " ", text)
    text = re.sub(r"\]\([^)]*\)", "]", text)
    text = re.sub(r"<[^>]*>", " ", text)
    return text


def _value(token: str) -> tuple[float, int, bool]:
    """``(value, decimals, is_percent)`` of a number as the text writes it."""
    percent = token.rstrip().endswith("%")
    token = token.rstrip("% ").replace(",", "").replace("−", "-")
    decimals = len(token.split(".")[1]) if "." in token else 0
    return float(token), decimals, percent


_PRINTED = re.compile(r"[-−]?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _printed_values(notebook) -> list[float]:
    texts = []
    for out in outputs(notebook):
        if "text" in out:
            texts.append(out["text"])
        for kind, value in out.get("data", {}).items():
            if kind == "text/plain" and str(value).startswith("<Figure"):
                continue  # "<Figure size 1100x425 with 2 Axes>" is not a result
            if kind.startswith("text/"):
                texts.append(value if isinstance(value, str) else "".join(value))
    values = []
    for match in _PRINTED.findall("\n".join(texts)):
        try:
            values.append(float(match.replace(",", "").replace("−", "-")))
        except ValueError:
            pass
    return values


def _code_values(notebook) -> set[float]:
    code = "\n".join(c.source for c in notebook.cells if c.cell_type == "code")
    code = re.sub(r"#.*", " ", code)  # a comment is prose, not a setting
    values = set()
    for match in re.findall(r"(?<![\w.])\d[\d_]*(?:\.\d+)?(?:e[-+]?\d+)?", code):
        value = float(match.replace("_", ""))
        values.add(value)
        if value < 1:
            values.add(round(value * 100, 6))  # 0.95 in code is "95%" in text
    return values


def _matches(value: float, decimals: int, percent: bool, printed: list[float]) -> bool:
    """Some printed number rounds to the quoted one at the quoted precision (signs aside)."""
    targets = [(abs(value), decimals)] + ([(abs(value) / 100, decimals + 2)] if percent else [])
    for target, places in targets:
        tolerance = 0.5 * 10 ** (-places) + 1e-9
        if any(abs(abs(p) - target) <= tolerance for p in printed):
            return True
    return False


def unbacked_numbers(path, used_allowances: set | None = None) -> list[tuple[str, str]]:
    """``(number, sentence)`` for every number of the lesson's text that nothing backs.

    The entries of ``ALLOWED`` that were needed go into ``used_allowances``.
    """
    notebook, _ = executed(path)
    printed = _printed_values(notebook)
    in_code = _code_values(notebook)
    stem = path.stem
    problems = []
    for cell in jupytext.read(path).cells:
        if cell.cell_type != "markdown":
            continue
        for line in _prose(cell.source).splitlines():
            structural = {n for pattern in _STRUCTURAL for m in pattern.finditer(line) for n in m.groups() if n}
            for token in _NUMBER.findall(line):
                value, decimals, percent = _value(token)
                written = token.rstrip("% ").strip()
                if written.lstrip("-−") in structural:
                    continue
                if value in in_code or _matches(value, decimals, percent, printed):
                    continue
                if (stem, written.lstrip("-−")) in ALLOWED:
                    if used_allowances is not None:
                        used_allowances.add((stem, written.lstrip("-−")))
                    continue
                problems.append((token.strip(), line.strip()))
    return problems


@pytest.mark.slow
@pytest.mark.parametrize("path", LESSONS, ids=lambda p: p.stem)
def test_lesson_text_quotes_only_printed_numbers(path):
    if path.stem in PENDING:
        pytest.xfail("lesson 5's sentences: the variational helper's part of issue 15")
    problems = unbacked_numbers(path)
    assert not problems, f"{path.name}: numbers in the text that no cell prints:\n" + "\n".join(
        f"  {number!r} in: {sentence}" for number, sentence in problems)
    # (an allowance that a printed number happens to back too is harmless: small integers come
    # and go with the outputs; test_allowed_entries_are_still_used drops the ones the text lost)


def test_the_rule_catches_an_unprinted_number():
    """The matcher itself: precision, percentages, thousands separators, structure."""
    assert _matches(*_value("1.17"), [1.1734]) and not _matches(*_value("1.17"), [1.24, 11.7])
    assert _matches(*_value("61 %"), [0.612]) and _matches(*_value("61%"), [61.2])
    assert _matches(*_value("1,879"), [1879.4]) and not _matches(*_value("1,879"), [1869.0])
    assert _matches(*_value("-451,829"), [-451829.2]) and not _matches(*_value("61"), [0.612])
    prose = _prose("the EKF is $x = 3.5$ wide, `n=7`, see [here](a/9.html), 2.30 m")
    assert _NUMBER.findall(prose) == ["2.30"]
    line = "# Lesson 7 — a 2×2 block, FastSLAM 2.0, lesson 4, in 2017"
    found = {n for pattern in _STRUCTURAL for m in pattern.finditer(line) for n in m.groups() if n}
    assert {"7", "2", "2.0", "4", "2017"} <= found


def test_allowed_entries_are_still_used():
    """A stale entry on the list would hide nothing; keep the list as short as the text needs."""
    texts = {p.stem: "\n".join(_prose(c.source) for c in jupytext.read(p).cells if c.cell_type == "markdown")
             for p in LESSONS}
    for (stem, number), reason in ALLOWED.items():
        assert stem in texts, f"ALLOWED names a lesson that does not exist: {stem}"
        assert re.search(rf"(?<![\w.]){re.escape(number)}(?![\w])", texts[stem]), \
            f"{stem}: {number} ({reason}) is no longer in the text: remove it from ALLOWED"
