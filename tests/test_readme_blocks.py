"""The generated blocks of README.md and docs/fidelity.md (issue 14 item 8).

The README's results table and the numbers of docs/fidelity.md are written by
``python -m oacfw.reporting.readme SWEEP README.md docs/fidelity.md`` from the paper run;
here the paper run is made afresh and every committed block must equal the generator's
output on it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from oacfw.errors import OacfwError
from oacfw.reporting import readme
from oacfw.reporting.blocks import fmt

ROOT = Path(__file__).resolve().parent.parent
DOCS = (ROOT / "README.md", ROOT / "docs" / "fidelity.md")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_committed_blocks_equal_the_generator_on_a_fresh_paper_run(doc, paper_sweep):
    text = doc.read_text()
    assert "<!-- oacfw:" in text
    assert readme.render(text, readme.Sweep.load(paper_sweep), str(doc)) == text, (
        f"{doc.name} is out of date: python -m oacfw.reporting.readme <paper run> "
        f"README.md docs/fidelity.md")


def test_check_mode_reports_a_stale_block_and_write_mode_fixes_only_the_block(
        paper_sweep, tmp_path, capsys):
    f = tmp_path / "doc.md"
    f.write_text("intro 1.23\n<!-- oacfw:paper-table -->\n| typed | 334 |\n"
                 "<!-- /oacfw:paper-table -->\ntail 4.56\n")
    assert readme.main([str(paper_sweep), str(f), "--check"]) == 1
    assert "-| typed | 334 |" in capsys.readouterr().out
    assert "typed" in f.read_text()  # --check writes nothing
    assert readme.main([str(paper_sweep), str(f)]) == 0
    new = f.read_text()
    assert new.startswith("intro 1.23\n") and new.endswith("tail 4.56\n")
    assert "typed" not in new and "| drdo | ding |" in new
    assert readme.main([str(paper_sweep), str(f), "--check"]) == 0


def test_unknown_block_and_missing_run_are_errors_naming_what_exists(paper_sweep):
    sweep = readme.Sweep.load(paper_sweep)
    with pytest.raises(OacfwError, match="unknown block <!-- oacfw:paper-tabel -->; known: .*"
                       "paper-table"):
        readme.render("<!-- oacfw:paper-tabel -->\n<!-- /oacfw:paper-tabel -->", sweep)
    with pytest.raises(OacfwError, match="no pink / drdo / kinematic run; found: .*ding / drdo"):
        sweep.find("pink", "drdo")


def test_number_format_hides_round_off_and_keeps_counts_whole():
    assert fmt(4.6e-15) == "< 1e-9" and fmt(-3e-12) == "< 1e-9"
    assert fmt(1997.0) == "1997" and fmt(0.0) == "0" and fmt(None) == "n/a"
    assert fmt(18.3216) == "18.3" and fmt(-0.040634) == "-0.0406"
    assert fmt(3.105e-05) == "3.11e-05" and fmt(float("nan")) == "n/a"
