"""docs/rl.md's numbers against the committed files they come from.

The page's first part quotes tables and figures that ``scripts/rl_docs.sh`` regenerates
(``docs/rl/*.md``, ``docs/results/...``) and the runs' own files. Every number of a section
must be found, at the precision the page prints it, among the numbers of the files that
section links (and, for the few sections that quote run folders or other sections without a
link, the files :data:`EXTRA_SOURCES` names): regenerate a table and forget the page, and this
fails. Left out, on purpose: integers up to 100 (counts of seeds, scenarios, minutes; the
goal's 10 %), sentences marked *ad hoc* (numbers of runs not kept, said so on the page), and the
few numbers checked here by computing them (:func:`test_computed_numbers_of_the_page`).
"""

import re
from pathlib import Path

import pytest

import formation_env as fe

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "rl.md"
RUNS = ROOT / "docs" / "rl" / "runs"
#: sections (by the start of their bold title) that quote files they do not link
EXTRA_SOURCES = {
    "The Free sanity benchmark": ["docs/rl/free_sanity.md"],
    "The goal (from scratch": ["docs/rl/free_sanity.md",
                               *[f"docs/rl/runs/{r}/{f}" for r in ("ppo_free_s0", "ppo_free_s1", "ppo_free_bc_s0")
                                 for f in ("eval.csv", "reference.json")]],
    "The goal of the issue, on Free.": ["docs/rl/free_sanity.md", "docs/rl/free_seeds.md",
                                        "docs/results/exploitability.md"],
}
#: numbers of a section that are computed by :func:`test_computed_numbers_of_the_page` instead
COMPUTED = {"Action units.": {"0.12", "0.89"}, "Five seeds each": {"52", "40"}}
NUMBER = re.compile(r"(?<![\w.\-])[+\-−]?\d[\d,]*(?:\.\d+)?(?:e[+-]?\d+)?(?![\w])")


def _first_part() -> str:
    text = DOC.read_text()
    return text[:text.index("## Release 0.1's runs")]


def _sections() -> list[tuple[str, str]]:
    """``(title, text)`` of every bold-titled section of the first part (the opening as ``""``)."""
    out = []
    for chunk in re.split(r"\n\s*\n(?=\*\*)", _first_part()):
        title = re.match(r"\*\*(.+?)\*\*", chunk)
        out.append((title.group(1) if title else "", chunk))
    return out


def _numbers(text: str) -> list[float]:
    return [float(tok.replace("−", "-").replace(",", "")) for tok in NUMBER.findall(text)]


def _half_unit(tok: str) -> float:
    """Half a unit in the last printed place; an integer printed with trailing zeros ("16,600") is
    taken at its significant digits."""
    t = tok.replace(",", "").lstrip("+-−")
    if "e" in t:
        mant, exp = t.split("e")
        places = len(mant.split(".")[1]) if "." in mant else 0
        return 0.5 * 10.0 ** (int(exp) - places)
    if "." in t:
        return 0.5 * 10.0 ** -len(t.split(".")[1])
    zeros = len(t) - len(t.rstrip("0"))
    return 0.5 * 10.0 ** zeros if zeros and len(t) > 3 else 0.5


def _found(tok: str, pool: list[float]) -> bool:
    x = abs(float(tok.replace("−", "-").replace(",", "")))
    tol = _half_unit(tok) * (1 + 1e-9)
    # as printed, or a count of samples in millions ("30.1 M"), a share in percent, seconds in minutes
    return any(abs(abs(y) * s - x) <= tol for y in pool for s in (1.0, 1e-6, 100.0, 1 / 60))


def _sources(title: str, text: str) -> list[Path]:
    linked = [(DOC.parent / link).resolve() for link in re.findall(r"\]\(([^)#]+)", text)]
    extra = [ROOT / p for key, files in EXTRA_SOURCES.items() if title.startswith(key) for p in files]
    return [p for p in dict.fromkeys(linked + extra) if p.is_file() and p.suffix in (".md", ".json", ".csv")]


def _quoted(title: str, text: str) -> list[str]:
    """The numbers a section prints that must be found in its sources."""
    skip = next((v for k, v in COMPUTED.items() if title.startswith(k)), set())
    body = re.sub(r"`[^`]*`|\]\([^)]*\)|[Rr]elease \d+\.\d+", " ", text)   # code, link targets, versions
    body = " ".join(s for s in re.split(r"(?<=[.;:])\s+", body) if "*ad hoc*" not in s)
    out = []
    for tok in NUMBER.findall(body):
        plain = tok.replace(",", "").lstrip("+-−")
        if tok in skip or ("." not in plain and "e" not in plain and float(plain) <= 100):
            continue
        out.append(tok)
    return out


@pytest.mark.parametrize("title", [t for t, _ in _sections()])
def test_every_number_of_a_section_is_in_the_files_it_quotes(title):
    text = dict(_sections())[title]
    sources = _sources(title, text)
    quoted = _quoted(title, text)
    if not quoted:
        return
    assert sources, f"section {title!r} prints {quoted} but links no data file"
    pool = [v for p in sources for v in _numbers(p.read_text())]
    missing = sorted({tok for tok in quoted if not _found(tok, pool)})
    assert not missing, (f"docs/rl.md, section {title!r}: {missing} not found in "
                         f"{[str(p.relative_to(ROOT)) for p in sources]}")


def test_the_check_fails_on_a_number_that_is_not_there():
    pool = _numbers("| run | 3.222 (2.925 – 3.601) | 30,064,640 | 16567.810 |")
    assert _found("3.22", pool) and _found("2.93", pool) and _found("30.1", pool) and _found("16,600", pool)
    assert not _found("3.23", pool) and not _found("16,700", pool) and not _found("2.90", pool)


def test_computed_numbers_of_the_page():
    from train import action_units
    from train.features import critic_dim

    assert f"{action_units.reference_scale('Formation-Free-v0'):.2f}" == "0.12"
    assert f"{action_units.reference_scale('Formation-RandomObstacles-v0'):.2f}" == "0.89"
    sc = fe.get_scenario("Formation-Free-v0")
    layout = fe.StateLayout(sc.formation.n_vehicles, sc.formation.dim, sc.n_obstacle_slots)
    assert critic_dim(layout) == 52 and 4 * layout.n == 40        # "52 inputs", "the team's 40 errors"
