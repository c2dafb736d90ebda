"""services/entrypoint.sh: the flags it fills in for each compose service (real sh, dry run)."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest
from deploy_helpers import SERVICES

ENTRYPOINT = SERVICES / "entrypoint.sh"


def dry_run(tmp_path: Path, *args: str, **env: str) -> tuple[int, str, str]:
    full = {"PATH": os.environ["PATH"], "HIRIL_ENTRYPOINT_PRINT": "1",
            "HIRIL_IDENT_FILE": str(tmp_path / "ident"), **env}
    out = subprocess.run(["sh", str(ENTRYPOINT), *args], capture_output=True, text=True, env=full, timeout=30)
    return out.returncode, out.stdout.strip(), out.stderr


def flag(cmd: str, name: str) -> str:
    m = re.search(rf"(?:^| ){re.escape(name)} (\S+)", cmd)
    assert m, f"{name} missing in {cmd!r}"
    return m.group(1)


CID = "4f3c2b1a0e9d" + "8" * 52
MOUNTINFO = f"1203 1180 0:31 /var/lib/docker/containers/{CID}/hostname /etc/hostname rw - ext4 /dev/vda rw\n"


def test_sim_gets_endpoint_run_and_a_worker_id_and_seed_from_the_container_id(tmp_path: Path) -> None:
    (tmp_path / "mountinfo").write_text(MOUNTINFO)
    rc, cmd, _ = dry_run(tmp_path, "sim", "--scenario", "2", HIRIL_ZENOH="tcp/10.0.0.5:7447", HIRIL_RUN="r1",
                         HIRIL_MOUNTINFO=str(tmp_path / "mountinfo"))
    assert rc == 0
    assert cmd.startswith("python -m hiril.sim ")
    assert flag(cmd, "--zenoh") == "tcp/10.0.0.5:7447"
    assert flag(cmd, "--run") == "r1"
    assert flag(cmd, "--scenario") == "2"
    assert flag(cmd, "--worker-id") == "sim-4f3c2b1a0e9d"
    assert int(flag(cmd, "--seed")) == 0x4f3c2b1
    assert (tmp_path / "ident").read_text().strip() == "sim-4f3c2b1a0e9d"


def test_outside_a_container_each_start_draws_a_fresh_random_id(tmp_path: Path) -> None:
    (tmp_path / "mountinfo").write_text("22 1 8:1 / / rw - ext4 /dev/sda1 rw\n")
    ids = [flag(dry_run(tmp_path, "operator", HIRIL_MOUNTINFO=str(tmp_path / "mountinfo"))[1], "--station-id")
           for _ in range(2)]
    assert all(re.fullmatch(r"op-[0-9a-f]{12}", i) for i in ids), ids
    assert ids[0] != ids[1]


def test_flags_given_explicitly_are_kept_and_not_duplicated(tmp_path: Path) -> None:
    rc, cmd, _ = dry_run(tmp_path, "operator", "--station-id", "op-0", "--zenoh=tcp/127.0.0.1:9", "--run", "x",
                         HIRIL_ZENOH="tcp/10.0.0.5:7447")
    assert rc == 0
    assert cmd.count("--station-id") == 1 and flag(cmd, "--station-id") == "op-0"
    assert cmd.count("--zenoh") == 1 and "--zenoh=tcp/127.0.0.1:9" in cmd
    assert cmd.count("--run") == 1
    assert not (tmp_path / "ident").exists(), "no id was made up, so none is recorded"


def test_router_listens_on_hiril_listen_and_gate_learner_get_no_ids(tmp_path: Path) -> None:
    rc, cmd, _ = dry_run(tmp_path, "router", HIRIL_LISTEN="tcp/127.0.0.1:17447")
    assert rc == 0 and cmd == "python -m hiril.router --listen tcp/127.0.0.1:17447"
    for role in ("gate", "learner"):
        rc, cmd, _ = dry_run(tmp_path, role)
        assert rc == 0 and cmd == f"python -m hiril.{role} --run default --zenoh tcp/127.0.0.1:7447"


@pytest.mark.parametrize("args", [(), ("bogus",)])
def test_missing_or_unknown_role_is_refused_with_the_list_of_roles(tmp_path: Path, args: tuple[str, ...]) -> None:
    rc, cmd, err = dry_run(tmp_path, *args)
    assert rc == 2 and cmd == ""
    assert "router, sim, gate, learner, operator" in err


def test_console_role_gets_endpoint_run_and_a_console_id(tmp_path: Path) -> None:
    (tmp_path / "mountinfo").write_text(MOUNTINFO)
    rc, cmd, _ = dry_run(tmp_path, "console", "--port", "8090", HIRIL_ZENOH="tcp/10.0.0.5:7447",
                         HIRIL_MOUNTINFO=str(tmp_path / "mountinfo"))
    assert rc == 0 and cmd.startswith("python -m hiril.console ")
    assert flag(cmd, "--zenoh") == "tcp/10.0.0.5:7447" and flag(cmd, "--run") == "default"
    assert flag(cmd, "--console-id") == "console-4f3c2b1a0e9d" and flag(cmd, "--port") == "8090"


def test_zenoh_mode_comes_from_hiril_zenoh_mode_unless_given(tmp_path: Path) -> None:
    rc, cmd, _ = dry_run(tmp_path, "gate", HIRIL_ZENOH_MODE="peer")
    assert rc == 0 and flag(cmd, "--zenoh-mode") == "peer"
    rc, cmd, _ = dry_run(tmp_path, "sim", "--zenoh-mode", "client", HIRIL_ZENOH_MODE="peer")
    assert rc == 0 and cmd.count("--zenoh-mode") == 1 and flag(cmd, "--zenoh-mode") == "client"
    rc, cmd, _ = dry_run(tmp_path, "router", HIRIL_ZENOH_MODE="peer")
    assert rc == 0 and "--zenoh-mode" not in cmd  # the router is a router
