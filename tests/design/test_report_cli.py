"""``groundstation design`` end to end: the paper's numbers in JSON, robot files, one-line errors.

The paper's Tables 2 and 3 are its cart-pendulum (``--model cart``) on the default robot
file; the default model is the wheeled robot.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.cli import main
from groundstation.design.report import run_design_command
from groundstation.design.robot_design import design_for_robot
from groundstation.errors import DesignError
from groundstation.robot import DEFAULT_ROBOT_FILE, load_robot
from tests.design.test_lqr import PAPER_ROWS

TEST_ROBOTS = Path(__file__).resolve().parent.parent / "robots"


def run_design(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", "design", *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def run_in_process(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """The same command through ``cli.main`` without paying the ~2 s interpreter start-up."""
    capsys.readouterr()
    try:
        main(["design", *args])
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def parse_one_json_line(stdout: str) -> dict[str, object]:
    lines = stdout.strip().splitlines()
    assert len(lines) == 1
    data = json.loads(lines[0])
    assert isinstance(data, dict)
    return data


def design_json_in_process(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, object]:
    code, out, err = run_in_process(capsys, *args, "--json")
    assert code == 0, err
    return parse_one_json_line(out)


@pytest.fixture(scope="module")
def paper_row_outputs() -> dict[tuple[float, float, float], subprocess.CompletedProcess[str]]:
    """All five of the paper's rows, each its own ``python -m groundstation design --json``.

    Started together: the cost is the interpreter start-up and imports, which run in parallel.
    """
    procs = {
        (q11, q22, r): subprocess.Popen(
            [
                sys.executable,
                "-m",
                "groundstation",
                "design",
                "--q11",
                str(q11),
                "--q22",
                str(q22),
                "--r",
                str(r),
                "--model",
                "cart",
                "--json",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for q11, q22, r, _, _ in PAPER_ROWS
    }
    results = {}
    for key, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        results[key] = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    return results


@pytest.mark.parametrize("row", PAPER_ROWS, ids=lambda row: "-".join(f"{v:g}" for v in row[:3]))
def test_json_reproduces_the_paper(
    paper_row_outputs: dict[tuple[float, float, float], subprocess.CompletedProcess[str]],
    row: tuple[float, float, float, float, float],
) -> None:
    q11, q22, r, k1, k2 = row
    result = paper_row_outputs[(q11, q22, r)]
    assert result.returncode == 0, result.stderr
    data = parse_one_json_line(result.stdout)
    gains = data["K"]
    assert isinstance(gains, list)
    assert [round(k, 4) for k in gains] == [k1, k2]
    assert data["stable"] is True
    assert data["states"] == 2
    poles = data["poles"]
    assert isinstance(poles, list)
    assert len(poles) == 2
    assert all(len(p) == 2 and p[0] < 0.0 and p[1] == 0.0 for p in poles)
    # Trace of A - B K: -(b K2), the closed-form sum of the poles.
    assert sum(p[0] for p in poles) == pytest.approx(-6.900239783 * gains[1], rel=1e-8)


def test_json_of_the_chosen_design_has_everything(capsys: pytest.CaptureFixture[str]) -> None:
    data = design_json_in_process(capsys, "--model", "cart")
    assert data["K"] == pytest.approx([29.6942, 4.1158], abs=5e-5)
    k_phi, k_phidot = data["K"]
    assert data["gains"] == {"k_x": 0.0, "k_xdot": 0.0, "k_phi": k_phi, "k_phidot": k_phidot}
    assert data["settling_time_s"] == pytest.approx(math.log(50) / 8.2595, rel=1e-4)
    assert data["cost_x0"] == pytest.approx(2.2669, abs=1e-4)
    assert data["discrete"] is False
    assert data["rate_hz"] is None
    checks = data["checks"]
    assert isinstance(checks, list)
    assert all(c["passed"] for c in checks)
    model = data["model"]
    assert isinstance(model, dict)
    assert model["plant"]["b"] == 0.1


def test_discrete_json(capsys: pytest.CaptureFixture[str]) -> None:
    data = design_json_in_process(capsys, "--rate", "500", "--model", "cart")
    assert data["discrete"] is True
    assert data["rate_hz"] == 500.0
    poles = data["poles"]
    assert isinstance(poles, list)
    assert all(math.hypot(re, im) < 1.0 for re, im in poles)
    assert data["K"] == pytest.approx([29.6942, 4.1158], rel=0.03)


def test_four_state_json(capsys: pytest.CaptureFixture[str]) -> None:
    data = design_json_in_process(
        capsys, "--states", "4", "--qx", "1000", "--qxdot", "100", "--b", "0.1"
    )
    gains = data["K"]
    assert isinstance(gains, list)
    assert len(gains) == 4
    assert data["gain_fields"] == ["k_x", "k_xdot", "k_phi", "k_phidot"]
    assert gains[0] == pytest.approx(-math.sqrt(1000.0 / 3.0), rel=1e-9)
    assert data["stable"] is True
    poles = data["poles"]
    assert isinstance(poles, list)
    assert all(p[0] < 0.0 for p in poles)


def test_four_state_defaults_are_the_gentle_position_hold(
    capsys: pytest.CaptureFixture[str],
) -> None:
    data = design_json_in_process(capsys, "--states", "4", "--model", "cart")
    assert data["weights"] == {
        "q_x": 0.1,
        "q_xdot": 0.0,
        "q_phi": 1650.0,
        "q_phidot": 25.0,
        "r": 3.0,
    }
    gains = data["K"]
    assert isinstance(gains, list)
    assert [round(k, 4) for k in gains] == [-0.1826, -1.0849, 31.3530, 4.4504]


def test_table_output(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_in_process(capsys, "--model", "cart")
    assert code == 0, err
    assert "29.6942" in out
    assert "4.1158" in out
    assert "closed loop stable" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--r", "0"), "R = 0 must be > 0"),
        (("--q22", "-5"), "not positive semidefinite"),
        (("--states", "4", "--qx", "0", "--qxdot", "0"), "q_x = 0 leaves the position x"),
        (("--qx", "1"), "--q-x only applies to the 4-state model"),
        (("--q-xdot", "1", "--b", "0.2"), "--q-xdot, --b only applies to the 4-state model"),
        (("--states", "4", "--b", "-1"), "b = -1"),
        (("--rate", "20"), "loop_hz bounds"),
        (("--q11", "1e6", "--q22", "0", "--r", "0.0001"), "outside the firmware's bounds"),
    ],
)
def test_bad_designs_are_one_line_errors(
    capsys: pytest.CaptureFixture[str], args: tuple[str, ...], message: str
) -> None:
    code, out, err = run_in_process(capsys, *args, "--json")
    assert code == 1
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("groundstation: ")
    assert message in lines[0]


def test_a_bad_design_in_a_subprocess_is_one_line_without_traceback() -> None:
    result = run_design("--states", "4", "--qx", "0", "--qxdot", "0", "--json")
    assert result.returncode == 1
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("groundstation: closed loop is not asymptotically stable")


def test_states_other_than_2_or_4_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_in_process(capsys, "--states", "3")
    assert code == 2
    assert out == ""
    assert err.strip().splitlines() == [
        "groundstation: Invalid value for '--states': --states must be 2 or 4, not 3 (see --help)"
    ]


def test_run_design_command_refuses_other_state_counts() -> None:
    with pytest.raises(DesignError, match="--states must be 2 or 4, not 3"):
        run_design_command(q11=1650.0, q22=25.0, r=3.0, rate_hz=None, as_json=True, states=3)


def test_the_default_is_the_wheeled_paper_robot(capsys: pytest.CaptureFixture[str]) -> None:
    data = design_json_in_process(capsys)
    assert data["model_name"] == "wheeled"
    assert data["robot_name"] == "paper"
    assert data["robot_file"] == str(DEFAULT_ROBOT_FILE)
    assert data["states"] == 2
    model = data["model"]
    assert isinstance(model, dict)
    assert model["dynamics"] == "wheeled"
    assert model["A"][1][0] == pytest.approx(29.02, abs=0.01)
    assert model["B"][1][0] == pytest.approx(3.978, abs=0.001)
    assert model["plant"]["G"] == 34.0
    assert data["K"] == pytest.approx(list(design_for_robot(load_robot()).K), rel=1e-12)
    assert data["weights"] == {"q_phi": 1650.0, "q_phidot": 25.0, "r": 3.0}
    cart = design_json_in_process(capsys, "--model", "cart")
    assert cart["model_name"] == "cart"
    assert cart["robot_name"] == "paper"


@pytest.mark.parametrize("name", ["heavy_tall", "lipo_2s"])
def test_a_robot_file(capsys: pytest.CaptureFixture[str], name: str) -> None:
    path = TEST_ROBOTS / f"{name}.toml"
    for states in (2, 4):
        data = design_json_in_process(capsys, "--robot", str(path), "--states", str(states))
        assert data["robot_name"] == name
        assert data["stable"] is True
        want = design_for_robot(load_robot(path), states=states)
        assert data["K"] == pytest.approx(list(want.K), rel=1e-12)


def test_options_override_the_files_weights(capsys: pytest.CaptureFixture[str]) -> None:
    data = design_json_in_process(
        capsys, "--model", "cart", "--q11", "1700", "--q22", "30", "--r", "1"
    )
    gains = data["K"]
    assert isinstance(gains, list)
    assert [round(k, 4) for k in gains] == [47.1937, 6.6090]  # Table 3, row 2
    data = design_json_in_process(
        capsys, "--states", "4", "--q-x", "1000", "--q-xdot", "100", "--model", "cart"
    )
    gains = data["K"]
    assert isinstance(gains, list)
    assert [round(k, 4) for k in gains] == [-18.2574, -15.2666, 58.3722, 9.4244]


def test_the_files_weights_choose_the_states(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    text = DEFAULT_ROBOT_FILE.read_text(encoding="utf-8")
    held = tmp_path / "held.toml"
    held.write_text(
        text.replace("q_x = 0.0 ", "q_x = 1000.0 ").replace("q_xdot = 0.0 ", "q_xdot = 100.0 "),
        encoding="utf-8",
    )
    data = design_json_in_process(capsys, "--robot", str(held))
    assert data["states"] == 4
    assert data["weights"] == {
        "q_x": 1000.0,
        "q_xdot": 100.0,
        "q_phi": 1650.0,
        "q_phidot": 25.0,
        "r": 3.0,
    }
    # A 2-state design of the same file: its paper law.
    assert design_json_in_process(capsys, "--robot", str(held), "--states", "2")["states"] == 2


def test_a_bad_robot_file_is_one_line_and_exit_1(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad = tmp_path / "bad.toml"
    text = DEFAULT_ROBOT_FILE.read_text(encoding="utf-8")
    bad.write_text(text.replace("mass_kg = 0.285                 # Table 1: m", "mass_kg = -1"))
    code, out, err = run_in_process(capsys, "--robot", str(bad), "--json")
    assert code == 1
    assert out == ""
    assert err.splitlines() == [f"groundstation: robot file {bad}: body.mass_kg = -1 must be > 0"]
    code, out, err = run_in_process(capsys, "--robot", str(tmp_path / "none.toml"))
    assert code == 1
    assert err.splitlines() == [
        f"groundstation: robot file {tmp_path / 'none.toml'}: cannot read it (No such file or "
        "directory)"
    ]


def test_a_bad_robot_file_in_a_subprocess_has_no_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "syntax.toml"
    bad.write_text('name = "x"\n[body\n', encoding="utf-8")
    result = run_design("--robot", str(bad), "--json")
    assert result.returncode == 1
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"groundstation: robot file {bad}: not valid TOML: ")
    assert "line 2" in lines[0]


def test_an_unknown_model_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_in_process(capsys, "--model", "bicycle")
    assert code == 2
    assert out == ""
    assert err.strip().splitlines() == [
        "groundstation: Invalid value for '--model': --model must be wheeled or cart, not "
        "'bicycle' (see --help)"
    ]


def test_the_table_names_the_robot_and_the_model(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_in_process(capsys, "--robot", str(TEST_ROBOTS / "heavy_tall.toml"))
    assert code == 0, err
    assert "robot 'heavy_tall': wheeled model (4 states)" in " ".join(out.split())
    assert f"{design_for_robot(load_robot(TEST_ROBOTS / 'heavy_tall.toml')).K[0]:.4f}" in out
