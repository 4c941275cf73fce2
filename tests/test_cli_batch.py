"""`vfa batch` (several commands in one process, as `make paper` runs them) and the reuse of a clamped wing's
`vfa stability` result while its config, modes and code are unchanged."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from tests.helpers import CONFIGS
from vfapipe.cli import app
from vfapipe.io.artefacts import recording_stages

runner = CliRunner()
CANTILEVER = str(CONFIGS / "cantilever.yaml")
HALE = str(CONFIGS / "hale_wing.yaml")


def test_batch_runs_each_command_as_on_its_own_and_stops_at_the_first_failure(tmp_path):
    out = tmp_path / "beam"
    common = f"--config {CANTILEVER} --out {out} --set 'loads.0.force_N=[0,0,-100]'"
    result = runner.invoke(app, ["batch", f"build-model {common}", f"vfa static {common} --json"])
    assert result.exit_code == 0, result.output
    assert (out / "modes.h5").is_file() and (out / "static.h5").is_file()
    alone = runner.invoke(app, ["static", "--config", CANTILEVER, "--out", str(out), "--set",
                                "loads.0.force_N=[0,0,-100]", "--json"])
    batched = [line for line in result.stdout.splitlines() if line.startswith("{")][-1]
    assert json.loads(batched)["displacements_m"] == json.loads(alone.stdout.strip().splitlines()[-1])[
        "displacements_m"]
    failed = runner.invoke(app, ["batch", f"build-model {common}", "static --no-such-option",
                                 f"build-model --config {CANTILEVER} --out {tmp_path / 'never'}"])
    assert failed.exit_code == 2 and "No such option" in failed.output
    assert not (tmp_path / "never").exists()  # stopped at the failing command
    bad = runner.invoke(app, ["batch", "   "])
    assert bad.exit_code == 2 and "COMMAND_LINES" in bad.stderr


def test_clamped_stability_is_reused_until_its_inputs_change(tmp_path):
    out = tmp_path / "hale"
    args = ["stability", "--config", HALE, "--out", str(out), "--json", "--set", "modes.n_modes=12"]

    def run(*extra: str) -> tuple[dict, bool]:
        with recording_stages() as events:
            result = runner.invoke(app, [*args, *extra])
        assert result.exit_code == 0, result.output
        [event] = [e for e in events if e.stage == "stability"]
        return json.loads(result.stdout.strip().splitlines()[-1]), event.recomputed

    first, recomputed = run()
    written = (out / "stability.json").read_bytes()
    assert recomputed
    again, recomputed = run()
    assert not recomputed and again == first and (out / "stability.json").read_bytes() == written
    faster, recomputed = run("--set", "flight.speed=25")
    assert recomputed and faster["speed_m_s"] == 25 and faster["eigenvalues"] != first["eigenvalues"]
    assert run("--set", "flight.speed=25")[1] is False
    assert run("--set", "flight.speed=25", "--force")[1] is True
