"""Forward motion on every path (trav_nav.experiments.forward_grid): the cells, the goal's count,
the summary, and a short grid driven with ground-truth perception, read back on a second run."""

import json

import pytest

from trav_nav.experiments import forward_grid
from trav_nav.experiments.forward_grid import Cell, cell_row, goal_met, grid_cells, run_grid, summary_markdown, totals

SHORT = dict(path_length=2.5)
SHORT_OVERRIDES = dict(start_offset=-0.3, stuck_time=5.0, settle_time=3.0, voxel_map={"standing_net": False})


def _row(trials, traversed, interventions=0, collisions=0, intervened=0):
    return {"trials": trials, "traversed": traversed, "traversed_intervened": intervened, "stuck": trials - traversed,
            "interventions": interventions, "collisions": collisions, "stops": 2, "mean_distance": 1.5}


def test_cells_are_every_combination_in_order():
    cells = grid_cells([0, 2], ["A", "B"], [0, 1], [None, 1003])
    assert len(cells) == 16
    assert cells[0] == Cell(0, "A", 0) and cells[1] == Cell(0, "A", 1) and cells[2] == Cell(0, "A", 0, 1003)
    assert cells[-1] == Cell(2, "B", 1, 1003)
    assert cells[0].folder() == "house0_A_path0" and cells[-1].folder() == "house2_B_look1003_path1"
    with pytest.raises(ValueError, match="unknown date"):
        grid_cells([0], ["C"], [0])
    with pytest.raises(ValueError, match="at least one"):
        grid_cells([0], ["A"], [])


def test_goal_counts_nine_of_ten_without_collision_or_intervention():
    assert goal_met(_row(10, 9)) and goal_met(_row(10, 10))
    assert not goal_met(_row(10, 8))
    assert not goal_met(_row(10, 10, interventions=1, intervened=1))
    assert not goal_met(_row(10, 10, collisions=1))
    assert goal_met(_row(3, 3)) and not goal_met(_row(3, 2))  # 90 % of 3 trials rounds up to 3
    assert not goal_met(_row(0, 0))


def test_summary_rows_and_totals():
    rows = [cell_row(Cell(0, "A", 0), _row(10, 9)), cell_row(Cell(1, "B", 2, 1004), _row(10, 4, interventions=3, intervened=2))]
    assert rows[0]["goal_met"] and not rows[1]["goal_met"]
    t = totals(rows)
    assert (t["trials"], t["traversed"], t["interventions"], t["cells"], t["cells_goal_met"]) == (20, 13, 3, 2, 1)
    md = summary_markdown(rows)
    assert "| 0 | A | default | 0 | 10 | 9 (0) | 1 | 0 | 0 | 2 | 1.50 | - | met |" in md
    assert "| 1 | B | 1004 | 2 | 10 | 4 (2) | 6 | 3 | 0 | 2 | 1.50 | - | not met |" in md
    assert "| all | | | | 20 | 13 | 7 | 3 | 0 | | | | 1 of 2 |" in md


def test_summary_says_what_held_the_robot_per_hold():
    held = {**_row(2, 0, interventions=2), "holds": 4, "held_by": {"class": 2, "traversability": 24, "net": 0},
            "held_parts": {"leaf": 20, "stalk": 4, "stem": 0, "floor": 2}}
    row = cell_row(Cell(0, "B", 1), held)
    assert (row["holds"], row["held_by"]["traversability"]) == (4, 24)
    md = summary_markdown([row])
    assert ("| 0 | B | default | 1 | 2 | 0 (0) | 2 | 2 | 0 | 2 | 1.50 | traversability 6.0, class 0.5 (leaf 5.0, stalk 1.0, floor 0.5) "
            "| not met |") in md
    assert cell_row(Cell(0, "A", 0), _row(1, 1))["holds"] == 0  # a row without hold records (another scenario's)
    assert forward_grid.main_hold_cause(row) == "traversability"
    assert forward_grid.main_hold_cause(cell_row(Cell(0, "A", 0), _row(1, 1))) is None
    tie = {**held, "held_by": {"class": 0, "traversability": 3, "net": 3}}
    assert forward_grid.main_hold_cause(tie) == "traversability"  # the first of HOLD_CAUSES on a tie
    none_held = {**held, "held_by": {"class": 0, "traversability": 0, "net": 0}}
    assert forward_grid.main_hold_cause(none_held) is None


def test_grid_drives_each_path_and_reads_finished_paths_back(tmp_path, monkeypatch):
    from trav_nav.experiments.closed_loop import GroundTruthPerception

    cells = [Cell(1, "B", 0), Cell(1, "B", 2)]
    perception = GroundTruthPerception()
    summary = run_grid(cells, perception, tmp_path, trials=1, **SHORT, progress=False, **SHORT_OVERRIDES)
    assert [r["traversed"] for r in summary["rows"]] == [1, 1]
    assert [r["collisions"] for r in summary["rows"]] == [0, 0]
    for cell in cells:
        report = json.loads((tmp_path / cell.folder() / "report.json").read_text())
        assert (report["setup"]["house_seed"], report["setup"]["path_index"], report["setup"]["variant"]) == (1, cell.path_index, "B")
        assert [t["mode"] for t in report["trials"]] == ["traversability"]  # no baseline
        assert (tmp_path / cell.folder() / "topdown.png").is_file()
    for name in ("forward_grid_summary.md", "forward_grid_summary.json", "forward_grid_summary.png"):
        assert (tmp_path / name).is_file()
    assert "| all | | | | 2 | 2 | 0 | 0 | 0 | | | | 2 of 2 |" in (tmp_path / "forward_grid_summary.md").read_text()

    # the same settings: both paths are read back, nothing is driven
    def no_driving(*a, **k):
        raise AssertionError("a finished path was driven again")

    monkeypatch.setattr("trav_nav.experiments.closed_loop.run_experiments", no_driving)
    again = run_grid(cells, perception, tmp_path, trials=1, **SHORT, progress=False, **SHORT_OVERRIDES)
    assert again["rows"] == summary["rows"]
    # other settings (another seed, another bundle under the same name) or resume=False: the paths are driven again
    with pytest.raises(AssertionError, match="driven again"):
        run_grid(cells[:1], perception, tmp_path, trials=1, seed=5, **SHORT, progress=False, **SHORT_OVERRIDES)
    with pytest.raises(AssertionError, match="driven again"):
        run_grid(cells[:1], perception, tmp_path, trials=1, identity="retrained", **SHORT, progress=False, **SHORT_OVERRIDES)
    # other code (another commit): the paths are driven again
    monkeypatch.setattr("trav_nav.model.bundle.code_version", lambda: "0.0.0+git.another")
    with pytest.raises(AssertionError, match="driven again"):
        run_grid(cells[:1], perception, tmp_path, trials=1, **SHORT, progress=False, **SHORT_OVERRIDES)
    with pytest.raises(AssertionError, match="driven again"):
        run_grid(cells[:1], perception, tmp_path, trials=1, **SHORT, resume=False, progress=False, **SHORT_OVERRIDES)


def test_grid_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="trials"):
        run_grid([Cell(0, "A", 0)], None, tmp_path, trials=0)
    with pytest.raises(ValueError, match="per cell"):
        run_grid([Cell(0, "A", 0)], None, tmp_path, trials=1, house_seed=3)
    with pytest.raises(ValueError, match="at least one cell"):
        run_grid([], None, tmp_path, trials=1)
    assert forward_grid.GOAL_TRAVERSED_SHARE == 0.9


def test_command_line_errors(tmp_path, capsys):
    from trav_nav.cli import main

    base = ["forward-grid", "--model", "ground_truth", "--out", str(tmp_path)]
    assert main(base + ["--variants", "C"]) == 2
    assert "unknown date" in capsys.readouterr().err
    assert main(base + ["--paths", "0,3"]) == 2
    assert "--paths must be 0-2" in capsys.readouterr().err
    assert main(base + ["--looks", "sunny"]) == 2
    assert "unknown look" in capsys.readouterr().err
    assert main(base + ["--threshold", "1.5"]) == 2
    assert "threshold must be in [0, 1]" in capsys.readouterr().err
    assert main(base + ["--map", "standing_foot_top=0.01"]) == 2
    assert "standing_foot_top" in capsys.readouterr().err
    assert main(base + ["--trials", "0"]) == 2
    assert "--trials must be >= 1" in capsys.readouterr().err
    assert main(["forward-grid", "--model", str(tmp_path / "missing.bundle"), "--out", str(tmp_path)]) == 2
    assert "not found" in capsys.readouterr().err
