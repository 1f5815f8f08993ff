"""trocar.Workspace steps a workspace in this process: the same plugins,
supervisors and loop as `trocar run`, file for file; Python can speak for an
instance it is handed (and for no other); bad input changes nothing."""
import json
import os
import pathlib
import subprocess

import pytest

import trocar

MAIN = "workspaces/lwa3-camera.toml"


@pytest.fixture
def plugins(root, monkeypatch):
    monkeypatch.setenv("TROCAR_PLUGIN_PATH", str(root / "target" / "release"))
    monkeypatch.chdir(root)


def files(run_dir):
    run_dir = pathlib.Path(run_dir)
    return {p.name: p.read_bytes() for p in sorted(run_dir.iterdir()) if p.is_file()}


def test_a_stepped_workspace_equals_trocar_run_file_for_file(root, plugins, tmp_path):
    out = subprocess.run(
        [str(root / "target" / "release" / "trocar"), "run", MAIN, "--json", "--runs-dir", str(tmp_path / "cli")],
        check=True, capture_output=True, text=True,
    )
    cli = json.loads(out.stdout)
    (cli_dir,) = (tmp_path / "cli").iterdir()
    ws = trocar.Workspace(MAIN, runs_dir=tmp_path / "py")
    ran = 0
    while not ws.done:
        ran += ws.step(7)  # in uneven chunks: stepping must not matter
    summary = ws.close()
    assert ran == summary["cycles"] == 100
    ours, theirs = files(summary["run_dir"]), files(cli_dir)
    assert sorted(ours) == sorted(theirs)
    assert "run.mcap" in ours and "tracker.metrics.csv" in ours
    for name in theirs:
        assert ours[name] == theirs[name], f"{name} differs"
    tracker = summary["metrics"]["trocar/lwa3-camera/tracker/metrics"]
    print(f"lwa3-camera stepped from Python: {len(ours)} files equal to trocar run's; "
          f"RCM max {tracker['rcm_error_max_m'] * 1e3:.6f} mm, {summary['safety']}")
    assert summary["safety"] == {"camera_arm": "ENGAGED"}
    assert tracker["rcm_error_max_m"] < 2e-3


def test_python_driving_the_surgeon_reproduces_the_scripted_run(root, plugins, tmp_path):
    ref = trocar.Workspace(MAIN, runs_dir=tmp_path, record=["surgeon/camera_command", "tracker/metrics"])
    ref.run()
    script = ref.history("surgeon/camera_command")
    tracked = ref.history("tracker/metrics")
    ref.close()
    assert len(script) == 100
    ws = trocar.Workspace(MAIN, drive=["surgeon"], runs_dir=tmp_path, record=["tracker/metrics"])
    for msg in script:
        ws.publish("surgeon/camera_command", msg)
        ws.step()
    assert ws.history("tracker/metrics") == tracked
    assert ws.close()["safety"] == {"camera_arm": "ENGAGED"}


def test_python_speaks_only_for_what_it_drives_and_bad_input_changes_nothing(root, plugins, tmp_path):
    ref = trocar.Workspace(MAIN, runs_dir=tmp_path, record=["camera_arm_driver/joint_state"])
    ref.run()
    expected = ref.history("camera_arm_driver/joint_state")
    ref.close()
    ws = trocar.Workspace(MAIN, runs_dir=tmp_path, record=["camera_arm_driver/joint_state"])
    joints = {"mode": "position", "values": [0.0] * 7}
    # Not driven: the controller and the surgeon are stepped by their plugins.
    with pytest.raises(trocar.TrocarError, match="stepped by its plugin"):
        ws.publish("camera_controller/joint_command", joints)
    with pytest.raises(trocar.TrocarError, match="stepped by its plugin"):
        ws.publish("surgeon/camera_command", {"u_alpha": 1.0, "u_beta": 0, "u_gamma": 0, "u_z": 0, "buttons": 0})
    with pytest.raises(trocar.TrocarError, match="has no output"):
        ws.publish("surgeon/nothing", {})
    with pytest.raises(trocar.TrocarError, match="no key"):
        ws.latest("tracker/nope")
    ws.run()
    # Nothing of that reached the robot: its motion is the reference run's.
    assert ws.history("camera_arm_driver/joint_state") == expected
    ws.close()
    with pytest.raises(trocar.TrocarError, match="closed"):
        ws.step()

    driven = trocar.Workspace(MAIN, drive=["surgeon"], runs_dir=tmp_path)
    with pytest.raises(trocar.TrocarError, match="not a CameraCommand"):
        driven.publish("surgeon/camera_command", {"u_alpha": 0.1})
    with pytest.raises(trocar.TrocarError):
        driven.publish("surgeon/camera_command",
                       {"u_alpha": float("nan"), "u_beta": 0.0, "u_gamma": 0.0, "u_z": 0.0, "buttons": 0})
    driven.step(5)
    assert driven.state("camera_arm") in ("READY", "IDLE")  # no command: never engaged
    driven.close()


def test_a_bad_workspace_raises_with_its_line(root, plugins, tmp_path):
    with pytest.raises(FileNotFoundError, match="no workspace file"):
        trocar.Workspace(tmp_path / "none.toml")
    text = (root / MAIN).read_text().replace('plugin = "driver-sim"', 'plugin = "driver-simm"')
    bad = root / "workspaces" / "pytest-bad.toml"
    bad.write_text(text)
    try:
        with pytest.raises(trocar.TrocarError, match=r"pytest-bad.toml:\d+.*driver-simm"):
            trocar.Workspace(bad, runs_dir=tmp_path)
        with pytest.raises(trocar.TrocarError, match="drive: no instance `nobody`"):
            trocar.Workspace(MAIN, drive=["nobody"], runs_dir=tmp_path)
        with pytest.raises(trocar.TrocarError, match="duration"):
            trocar.Workspace(MAIN, duration=-1.0, runs_dir=tmp_path)
    finally:
        bad.unlink()
    assert not any(tmp_path.iterdir()), "a refused workspace writes no run directory"
    with pytest.raises(trocar.TrocarError, match="no key trocar/lwa3-camera/tracker/nope"):
        trocar.Workspace(MAIN, runs_dir=tmp_path, record=["tracker/nope"])
