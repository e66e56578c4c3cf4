"""``encomp scenario generate`` and ``encomp eval --suite``: the family worlds as files, the
splits, and every argument checked before any world is generated or run."""
import dataclasses
import json

import pytest

from encomp.cli import main
from encomp.sim import load_scenario
from encomp.sim.families import generate_family


def test_scenario_generate_writes_a_file_that_loads(tmp_path, capsys):
    out = tmp_path / "sub" / "t.toml"
    assert main(["scenario", "generate", "terrain", "--seed", "2", "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    assert load_scenario(out) == dataclasses.replace(generate_family("terrain", 2), source=str(out))
    assert main(["scenario", "check", str(out)]) == 0
    assert "terrain-2: 120 x 120 m" in capsys.readouterr().out


def test_scenario_show_draws_moving_and_elevated_threats(tmp_path, capsys):
    for family, seed in (("open-timing", 0), ("elevated", 7)):
        toml, png = tmp_path / f"{family}.toml", tmp_path / f"{family}.png"
        assert main(["scenario", "generate", family, "--seed", str(seed), "--out", str(toml)]) == 0
        assert main(["scenario", "show", str(toml), "--out", str(png)]) == 0
        assert png.stat().st_size > 10_000


@pytest.mark.parametrize("args, expected", [
    (["bogus", "--seed", "1"], ["FAMILY: unknown family 'bogus'", "known: street-grid-patrol"]),
    (["terrain", "--seed", "-3"], ["--seed must be an int >= 0, got -3"]),
    (["regression", "--seed", "3"], ["--seed: the regression family has worlds 0..2"]),
])
def test_scenario_generate_checks_its_arguments(tmp_path, capsys, args, expected):
    out = tmp_path / "x.toml"
    assert main(["scenario", "generate", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert all(s in err for s in expected) and not out.exists()


@pytest.mark.parametrize("extra, expected", [
    (["--suite", "dev", "--families", "terrain,bogus"], ["--families: unknown family 'bogus'", "known: "]),
    (["--suite", "test"], ["--suite: unknown split 'test'", "known: dev, report"]),
    (["--suite", "dev", "--worlds", "101"], ["--worlds must be an int in [1, 100]", "101"]),
    (["--suite", "dev", "--scenarios", "urban"], ["--scenarios cannot be combined with --suite"]),
    (["--suite", "dev", "--planners", "nope"], ["--planners", "'nope'"]),
    (["--families", "terrain"], ["--families needs --suite"]),
])
def test_eval_suite_checks_before_any_world_or_run(tmp_path, capsys, extra, expected):
    out = tmp_path / "ev"
    rc = main(["eval", "--planners", "straight-line", "--max-time", "1", "--no-plots", "--out", str(out), *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("encomp: error: ") and "\n" not in err
    assert all(s in err for s in expected), err
    assert not out.exists()  # nothing generated, nothing written


def test_eval_suite_runs_end_to_end_and_resumes(tmp_path, capsys):
    out = tmp_path / "ev"
    args = ["eval", "--suite", "dev", "--families", "terrain", "--worlds", "1", "--seeds", "1", "--max-time", "5",
            "--planners", "straight-line", "--out", str(out)]
    assert main(args) == 0
    rows = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    assert [(r["key"], r["status"]) for r in rows] == [("terrain-0|straight-line|0", "ok")]
    assert load_scenario(out / "worlds" / "terrain-0.toml") == dataclasses.replace(
        generate_family("terrain", 0), source=str(out / "worlds" / "terrain-0.toml"))
    fam = json.loads((out / "families.json").read_text())
    assert fam["terrain"]["straight-line"]["runs"] == 1
    assert (out / "families.md").exists() and (out / "plots" / "terrain-0_trajectories.png").exists()
    assert main(args) == 0  # resumes: the world matches, the row is kept
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1
    # a world file that is not what the generator draws is refused before any run
    w = out / "worlds" / "terrain-0.toml"
    w.write_text(w.read_text().replace("time_limit_s = 300.0", "time_limit_s = 301.0"))
    capsys.readouterr()
    assert main(args) == 2
    assert "terrain-0.toml: differs from world 'terrain-0'" in capsys.readouterr().err
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1


def test_eval_report_suite_uses_the_report_seeds(tmp_path):
    out = tmp_path / "ev"
    assert main(["eval", "--suite", "report", "--families", "regression", "--worlds", "1", "--seeds", "1",
                 "--max-time", "1", "--planners", "straight-line", "--no-plots", "--no-logs", "--out", str(out)]) == 0
    rows = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    assert [r["key"] for r in rows] == ["forest|straight-line|1000"]
    assert not (out / "worlds").exists()  # the regression worlds are the bundled files
