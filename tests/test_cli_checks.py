"""Commands check the names and paths they are given before any work: a bad one exits 2 with
one message naming the option, the bad value and (for names) the known ones, and writes nothing."""
import pytest

from encomp.cli import main
from encomp.sim import scenario_path


@pytest.fixture
def broken(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[world\n")
    return p


@pytest.mark.parametrize("extra, expected", [
    (["--planners", "straight-line,bogus"], ["--planners", "'bogus'", "known: straight-line", "encomp-phi"]),
    (["--scenarios", "urban,no-such-world"], ["--scenarios", "no-such-world", "known names: ", "urban"]),
    (["--scenarios", "BROKEN"], ["--scenarios", "broken.toml", "malformed TOML"]),
    (["--faults", "gps-dropout,nope"], ["--faults", "'nope'", "known: none, gps-dropout"]),
    (["--perception-set", "cover.nope=1"], ["--perception-set", "cover.nope"]),
    (["--perception-set", "cover.facade_link_m=-1"], ["--perception-set", "facade_link_m", "-1"]),
])
def test_eval_checks_every_name_before_the_first_run(tmp_path, capsys, broken, extra, expected):
    out = tmp_path / "ev"
    extra = [str(broken) if a == "BROKEN" else a for a in extra]
    args = ["eval", "--scenarios", "urban", "--planners", "straight-line", "--seeds", "1", "--max-time", "1",
            "--no-plots", "--out", str(out)]
    rc = main(args + extra)
    cap = capsys.readouterr()
    assert rc == 2
    err = cap.err.strip()
    assert err.startswith("encomp: error: ") and "\n" not in err
    for s in expected:
        assert s in err
    assert not out.exists()  # no rows, no folder
