"""Every scenario key checked at load (issue 14): malformed values -- wrong type, NaN, inf, out of
range, unknown choice -- fed to every key of SCENARIO_SCHEMA (the cases are derived from the
schema, so keys added later are covered too) end with exit status 2 and one
`simulate: error:` line naming the file, the table and the key; never a traceback."""
from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from dataclasses import fields

import pytest
from conftest import REPO

from runtime import simulate
from runtime.heading import HeadingParams
from runtime.leash import LeashParams
from runtime.safety import DEFAULT_WEIGHTS, SafetyParams
from runtime.scenario import (AGENT_SCHEMA, CONTROLLER_SCHEMA, LEASH_SCHEMA, OPTIONS_SCHEMA, SAFETY_SCHEMA,
                              SCENARIO_SCHEMA, AgentSpec, ControllerSpec, Scenario, ScenarioError, builtin_names,
                              load_scenario, parse_scenario)
from runtime.schema import ListOf, MapOf, Number, SchemaError, Table, Text, validate
from runtime.simulator import SimOptions

BASE = {  # a valid scenario that touches every table
    "description": "schema test", "duration": 0.1, "control_period": 0.001,
    "agents": {"dog": {"model": "vision60", "sequence": [[], ["FL", "FR", "HL", "HR"]], "cycle": False,
                       "pose": "stand", "height": 0.45, "lift": 0.03, "fall_height": 0.1,
                       "controller": {"type": "joint_pd", "kp": 150.0, "kd": 3.0}}},
    "options": {"drift_tol": 1e-9},
}


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def to_toml(data: dict, prefix: str = "") -> str:
    """Scalars and inline tables first, then [sub.tables] (the shape of runtime/scenarios/*.toml)."""
    head, tails = [], []
    for k, v in data.items():
        if isinstance(v, dict) and v and all(isinstance(x, dict) for x in v.values()) and k == "agents":
            for name, agent in v.items():
                tails.append(to_toml(agent, f"{prefix}{k}.{name}"))
        elif isinstance(v, dict) and k in ("controller", "options"):
            tails.append(to_toml(v, f"{prefix}{k}" if not prefix else f"{prefix}.{k}"))
        else:
            head.append(f"{k} = {toml_value(v)}")
    text = (f"[{prefix}]\n" if prefix else "") + "\n".join(head) + "\n"
    return text + "".join("\n" + t for t in tails)


def set_path(data: dict, path: tuple[str, ...], value) -> None:
    d = data
    for key in path[:-1]:
        key = "dog" if key == "<name>" else key
        d = d.setdefault(key, {})
    d[path[-1]] = value


def cases():
    for path, spec in SCENARIO_SCHEMA.leaves():
        for bad in spec.malformed():
            yield pytest.param(path, bad, id=".".join(path).replace("<name>", "dog") + "=" + repr(bad)[:20])


def run_main(tmp_path, data, capsys, *extra):
    f = tmp_path / "case.toml"
    f.write_text(to_toml(data))
    rc = simulate.main(["--scenario", str(f), "--quiet", "--out", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err
    return rc, err, f


def test_base_scenario_is_valid(tmp_path):
    f = tmp_path / "base.toml"
    f.write_text(to_toml(BASE))
    sc = load_scenario(str(f))
    assert sc.agents["dog"].controller.kp == 150.0 and sc.options == {"drift_tol": 1e-9}


@pytest.mark.parametrize("path, bad", list(cases()))
def test_every_key_rejects_malformed_values(tmp_path, capsys, path, bad):
    data = copy.deepcopy(BASE)
    set_path(data, path, bad)
    rc, err, f = run_main(tmp_path, data, capsys)
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("simulate: error:"), err
    assert str(f) in lines[0]
    key = path[-1]
    assert f"'{key}" in lines[0] or f"[{'.'.join(path).replace('<name>', 'dog')}]" in lines[0] \
        or f"{key}." in lines[0], lines[0]
    assert "Traceback" not in err


ISSUE_CASES = [  # the values tried in issue 14, through the real command line
    ("[agents.dog]\nmodel = 'vision60'\nsequence = [[]]\nq0 = { z = nan }\n", "[agents.dog]: key 'q0.z'", "nan"),
    ("[agents.dog]\nmodel = 'vision60'\nsequence = [[]]\nq0 = { z = inf }\n", "[agents.dog]: key 'q0.z'", "inf"),
    ("[agents.dog]\nmodel = 'vision60'\nsequence = [[]]\n[agents.dog.controller]\ntype = 'joint_pd'\nkp = nan\n",
     "[agents.dog.controller]: key 'kp'", "nan"),
    ("duration = inf\n[agents.dog]\nmodel = 'vision60'\nsequence = [[]]\n", "key 'duration'", "inf"),
    ("duration = 'long'\n[agents.dog]\nmodel = 'vision60'\nsequence = [[]]\n", "key 'duration'", "'long'"),
    ("[agents.dog]\nmodel = 'vision60'\nsequence = [[]]\nperturb_q = { yaw = 'a lot' }\n",
     "[agents.dog]: key 'perturb_q.yaw'", "'a lot'"),
    ("[agents.dog]\nmodel = 'vision60'\nsequence = [[]]\nfall_height = nan\n", "[agents.dog]: key 'fall_height'", "nan"),
    ("[agents.dog]\nmodel = 'vision60'\nsequence = [[]]\npose = 'stand'\nheight = 'tall'\n",
     "[agents.dog]: key 'height'", "'tall'"),
]


@pytest.mark.parametrize("text, where, shown", ISSUE_CASES)
def test_issue_cases_through_the_cli(tmp_path, text, where, shown):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    res = subprocess.run([sys.executable, "-m", "runtime.simulate", "--scenario", str(f), "--quiet"],
                         capture_output=True, text=True, cwd=REPO)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].startswith(f"simulate: error: {f}") and where in lines[0] and shown in lines[0], lines[0]


@pytest.mark.parametrize("value", ["inf", "nan", "-1", "0"])
def test_duration_override_is_checked(tmp_path, capsys, value):
    rc, err, _ = run_main(tmp_path, copy.deepcopy(BASE), capsys, "--duration", value)
    assert rc == 2 and err.count("\n") == 1 and "command line: key '--duration': must be a finite number > 0" in err


def test_valid_choices_are_listed():
    data = copy.deepcopy(BASE)
    data["agents"]["dog"]["pose"] = "sit"
    with pytest.raises(ScenarioError, match=r"x \[agents.dog\]: key 'pose': must be one of 'zero', 'stand', 'gait', "
                                            r"got 'sit'"):
        parse_scenario(data, "x")
    data = copy.deepcopy(BASE)
    del data["agents"]["dog"]["model"]
    with pytest.raises(ScenarioError, match=r"\[agents.dog\]: key 'model': is required"):
        parse_scenario(data, "x")
    data = copy.deepcopy(BASE)
    data["agents"].update({"a": {"model": "human"}, "b": {"model": "human"}})
    with pytest.raises(ScenarioError, match=r"key 'agents': allows at most 2 entries"):
        parse_scenario(data, "x")


def test_numbers_are_normalised_and_builtins_load():
    clean = validate({"duration": 3, "agents": {"d": {"model": "m", "initial_domain": 1}}}, SCENARIO_SCHEMA, "f")
    assert isinstance(clean["duration"], float) and isinstance(clean["agents"]["d"]["initial_domain"], int)
    with pytest.raises(SchemaError, match="must be an integer >= 0, got 1.5"):
        validate({"agents": {"d": {"model": "m", "initial_domain": 1.5}}}, SCENARIO_SCHEMA, "f")
    for name in builtin_names():
        assert load_scenario(name).agents


def test_schema_covers_every_dataclass_field():
    """The schema and the dataclasses name the same keys (a key added to one must be added to the other)."""
    assert set(SCENARIO_SCHEMA.fields) == {f.name for f in fields(Scenario)} - {"name", "source"}
    assert set(AGENT_SCHEMA.fields) == {f.name for f in fields(AgentSpec)}
    assert set(CONTROLLER_SCHEMA.fields) == {f.name for f in fields(ControllerSpec)}
    assert set(OPTIONS_SCHEMA.fields) == {f.name for f in fields(SimOptions)} - {"control_period", "fall_height"}
    from runtime.scenario import SYNC_KEYS

    assert set(LEASH_SCHEMA.fields) == {f.name for f in fields(LeashParams)} | {"enabled"} | set(SYNC_KEYS)
    assert set(SAFETY_SCHEMA.fields) == ({f.name for f in fields(SafetyParams)} - {"lam"}) | {"lambda"}
    assert set(SAFETY_SCHEMA.fields["weights"].fields) == set(DEFAULT_WEIGHTS)
    assert set(SAFETY_SCHEMA.fields["heading"].fields) == {f.name for f in fields(HeadingParams)}


def test_schema_building_blocks():
    t = Table({"n": Number(min=1, max=2), "s": Text(choices=("a",)), "m": MapOf(ListOf(Number(), max_len=1))})
    assert validate({"n": 1.5, "s": "a", "m": {"k": [0]}}, t, "f") == {"n": 1.5, "s": "a", "m": {"k": [0.0]}}
    with pytest.raises(SchemaError, match=r"^f: key 'm.k': must have 0..1 entries, got 2$"):
        validate({"m": {"k": [1, 2]}}, t, "f")
    with pytest.raises(SchemaError, match=r"^f: key 'n': must be a finite number >= 1 and <= 2, got 3$"):
        validate({"n": 3}, t, "f")
    with pytest.raises(SchemaError, match=r"^f: key 'n': must be a finite number >= 1 and <= 2, got true$"):
        validate({"n": True}, t, "f")
