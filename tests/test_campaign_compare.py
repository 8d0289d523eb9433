"""runtime/campaign_compare.py: campaigns side by side, counted from their rows."""
import json

import pytest

from runtime import campaign_compare as CC
from runtime import campaign_rows as C


def _row(run, category, collision, agent="dog", fb=None, md=0.3):
    r = {c: None for c in C.NAMES}
    fall = category in C.FALLS
    r.update(run=run, seed=run, status="ok" if category == "ok" else "stopped", category=category, fall=fall,
             fall_agent=agent if fall else "", collision=collision, closest_agent="human" if collision else "dog",
             sim_time=50.0 if category == "ok" else 10.0, min_distance=md, violations=5 if collision else 0,
             qp_infeasible=0 if fb is None else 3, fallback_slack=0 if fb is None else 3, fallback_baseline=0,
             first_fallback=fb, last_fallback=fb, wall_time=1.0)
    return r


def _campaign(folder, rows, qp=True):
    folder.mkdir()
    C.write_rows(folder / "runs.csv", rows)
    (folder / "campaign.json").write_text(json.dumps({"scenario": "obstacles", "qp": qp}))
    return folder


def test_rows_and_pairs_count_the_runs(tmp_path, capsys):
    a = _campaign(tmp_path / "qp", [_row(0, "ok", True), _row(1, "trip", False, fb=9.8), _row(2, "ok", False),
                                    _row(3, "fall", True, agent="human", md=-0.01)])
    b = _campaign(tmp_path / "noqp", [_row(0, "ok", True), _row(1, "ok", True), _row(2, "ok", True)], qp=False)
    assert CC.main([str(a), str(b), "--common"]) == 0
    out = capsys.readouterr().out.splitlines()
    qp = next(line for line in out if line.startswith("| qp |"))
    noqp = next(line for line in out if line.startswith("| noqp, no QP |"))
    # --common: run 3 is only in the first folder, so it is left out of both rows
    assert qp.split(" | ")[1:4] == ["3", "1", "1 (human 1; 6-79 %)"]
    assert "1 of 1" in qp  # the stopped run had a fallback before its stop
    assert noqp.split(" | ")[1:4] == ["3", "0", "3 (human 3; 44-100 %)"]
    pairs = CC.paired(CC.load(a)[1], CC.load(b)[1])
    assert pairs == {"runs": 3, "collision": {"both": 1, "only_first": 0, "only_second": 2},
                     "fall": {"both": 0, "only_first": 1, "only_second": 0}}
    assert any(line.startswith("| noqp, no QP | 3 | 1 / 0 / 2 | 0 / 1 / 0 |") for line in out)


def test_a_folder_without_runs_is_exit_2(tmp_path, capsys):
    assert CC.main([str(tmp_path)]) == 2
    assert "no runs.csv" in capsys.readouterr().err


def test_a_folder_from_before_an_added_column_is_read_for_comparison_only(tmp_path, capsys):
    """A runs.csv written before the columns campaign_rows.ADDED (the 1000-run campaign of 2026-12-22):
    campaign_compare reads it with those columns empty; a campaign resuming in it is refused."""
    a = _campaign(tmp_path / "new", [_row(0, "ok", True), _row(1, "trip", False, fb=9.8)])
    old = tmp_path / "old"
    old.mkdir()
    lines = (a / "runs.csv").read_text().splitlines()
    keep = [i for i, c in enumerate(lines[0].split(",")) if c not in C.ADDED]
    assert len(keep) == len(C.NAMES) - len(C.ADDED)
    import csv
    import io

    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows([[r[i] for i in keep] for r in rows])
    (old / "runs.csv").write_text(buf.getvalue())
    (old / "campaign.json").write_text((a / "campaign.json").read_text())
    got = C.read_rows(old / "runs.csv", older=True)
    assert [r["run"] for r in got] == [0, 1] and all(r[c] is None for r in got for c in C.ADDED)
    assert [{k: v for k, v in r.items() if k not in C.ADDED} for r in got] == \
        [{k: v for k, v in r.items() if k not in C.ADDED} for r in C.read_rows(a / "runs.csv")]
    with pytest.raises(C.CampaignError, match="columns are not this version"):
        C.read_rows(old / "runs.csv")
    assert CC.main([str(a), str(old), "--common"]) == 0
    assert any(line.startswith("| old |") for line in capsys.readouterr().out.splitlines())
