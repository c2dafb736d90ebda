"""RunDir records which code, machine and command started a run (starts.jsonl)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

from hiril.train.rundir import RunDir, code_version


def test_code_version_is_this_checkouts_commit() -> None:
    root = Path(__file__).resolve().parents[2]
    head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True)
    v = code_version()
    if head.returncode == 0:  # a git checkout (CI's fresh clone is one)
        assert v.removesuffix("+dirty") == head.stdout.strip()
    else:
        assert v.startswith("hiril ") or v == "unknown"


def test_each_start_is_appended_with_code_machine_command_and_state(tmp_path: Path) -> None:
    rd = RunDir(tmp_path / "run").create({"algo": "hiril"})
    assert rd.starts() == []
    rd.record_start("hiril.train", episode=0, env_steps=0)
    rd.record_start("hiril.learner", episode=7, env_steps=1234)
    starts = RunDir(tmp_path / "run").starts()
    assert [(x["role"], x["episode"], x["env_steps"]) for x in starts] == [("hiril.train", 0, 0),
                                                                          ("hiril.learner", 7, 1234)]
    assert all(x["code"] == code_version() and "CPUs" in x["machine"] and isinstance(x["argv"], list) for x in starts)
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00$", starts[0]["time"])
