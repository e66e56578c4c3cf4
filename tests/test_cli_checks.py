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


@pytest.mark.parametrize("extra, expected", [
    (["--planner", "bogus"], ["--planner", "'bogus'", "known: ", "phi-grid"]),
    (["--scenario", "no-such-world"], ["--scenario", "no-such-world", "known names: ", "urban"]),
    (["--max-time", "-1"], ["--max-time", "-1"]),
])
def test_demo_checks_its_names_before_it_writes(tmp_path, capsys, extra, expected):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--max-time", "1", *extra]) == 2
    err = capsys.readouterr().err
    for s in expected:
        assert s in err
    assert not out.exists()


def test_atave_show_checks_vantage_before_the_scenario_is_built(tmp_path, capsys):
    png = tmp_path / "a.png"
    assert main(["atave", "show", "urban", "--vantage", "0", "--out", str(png)]) == 2
    assert "--vantage" in capsys.readouterr().err and not png.exists()


def test_loc_eval_checks_variants_and_worlds_before_the_first_drive(tmp_path, capsys):
    # the GPS drive (not skipped here) would run first and print its figures
    assert main(["loc-eval", "--seeds", "1", "--no-plaza", "--scenarios", "urban", "--variants", "scan,nope"]) == 2
    cap = capsys.readouterr()
    assert "--variants" in cap.err and "'nope'" in cap.err and "scan_tight" in cap.err and cap.out == ""
    no_route = tmp_path / "no_route.toml"  # a scenario without the reference route the drive follows
    no_route.write_text(scenario_path("urban").read_text().replace("covert_route", "#covert_route"))
    assert main(["loc-eval", "--seeds", "1", "--no-plaza", "--scenarios", str(no_route)]) == 2
    cap = capsys.readouterr()
    assert "--scenarios" in cap.err and "no_route.toml" in cap.err and "covert_route" in cap.err and cap.out == ""
    assert main(["loc-eval", "--no-gps", "--plaza-steps", "-5"]) == 2
    assert "--plaza-steps" in capsys.readouterr().err


def test_dataset_build_checks_out_and_workers_before_building(tmp_path, capsys):
    raw = tmp_path / "raw"
    raw.mkdir()
    folder = tmp_path / "a_folder"
    folder.mkdir()
    assert main(["dataset", "build", str(raw), "--out", str(folder), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "a_folder" in err
    assert main(["dataset", "build", str(raw), "--out", str(tmp_path / "d.h5"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err


def test_train_checks_out_and_threads_first(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    assert main(["train", str(tmp_path / "d.h5"), "--out", str(a_file), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "a_file" in err
    assert main(["train", str(tmp_path / "d.h5"), "--out", str(tmp_path / "t"), "--threads", "0"]) == 2
    assert "--threads" in capsys.readouterr().err
