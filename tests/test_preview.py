"""Value of preview (ocp.preview, cvtplan preview): energy against the horizon."""
from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import BOREALTC, needs_borealtc
from test_mpc import PARAMS, RATE, _csv, stop_and_go

from cvtplan.cli.main import main
from cvtplan.missions.importer import import_log
from cvtplan.ocp.controllers.mpc import MpcOptions, RecedingHorizon, controller_mission
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.studies.preview import preview_study
from cvtplan.parameters.params import CvtParams, load

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _check_ladder(rows, horizons):
    """Energies of one mission's rows: never below the optimum (plan's energy, within 1e-6),
    non-increasing in the horizon, the full mission equal to the optimum."""
    mpc = [r for r in rows if r.horizon_s not in (None, 0.0)]
    assert [r.horizon_s for r in mpc] == sorted(horizons)
    e = [r.battery_energy_J for r in mpc]
    opt = rows[-1].optimal_battery_energy_J
    assert rows[-1].horizon == "full mission" and rows[-1].battery_energy_J == opt
    for a, b in zip(e, e[1:], strict=False):
        assert b <= a * (1 + 1e-6), e
    assert all(x >= opt * (1 - 1e-6) for x in e)
    assert all(r.feasible for r in mpc)


#: test_mpc's robot with a light, efficient CVT (0.5 kg, a constant 97 %): here the CVT saves
#: against direct drive (about 5 % at the optimum), so the share of the saving kept is defined
#: (with test_mpc's robot direct drive needs less, and the share is None).
SAVING_PARAMS = PARAMS.replace(cvt=CvtParams(max_ratio_rate_per_s=RATE, mass_kg=0.5, efficiency_model="constant",
                                             efficiency=0.97))


def test_study_rows_on_a_short_mission():
    rows = preview_study([stop_and_go()], SAVING_PARAMS, (1.0, 5.0), step_s=0.5)
    _check_ladder(rows, (1.0, 5.0))
    # horizon 0: the causal policy, simulated independently of the MPC (ocp.controllers.policy_eval)
    pol = rows[0]
    assert pol.horizon == "policy" and pol.horizon_s == 0.0
    assert pol.battery_energy_J >= pol.optimal_battery_energy_J * (1 - 1e-4)
    r1 = next(r for r in rows if r.horizon_s == 1.0)
    assert r1.excess_percent > 0.1          # one second of preview loses measurably
    # the share of the saving kept, against independent runs: the optimum and direct drive
    # from plan() on the controller's grid (no further splitting, no mesh refinement), the
    # 1 s controller's energy from a receding-horizon run of its own
    grid = controller_mission(stop_and_go(), MpcOptions().dt_s)
    ref = plan(grid, SAVING_PARAMS, PlanOptions(max_interval_s=np.inf, tol=None))
    opt, d = ref.cvt.battery_energy_J, ref.direct.evaluation.battery_energy_J
    assert ref.direct.feasible and d > opt * 1.03          # the CVT saves here: the share is defined
    mpc = RecedingHorizon(SAVING_PARAMS, 1.0, 0.5).run(stop_and_go()).battery_energy_J
    assert r1.optimal_battery_energy_J == pytest.approx(opt, rel=1e-6)
    assert r1.direct_battery_energy_J == pytest.approx(d, rel=1e-12)
    assert r1.battery_energy_J == pytest.approx(mpc, rel=1e-6)
    assert r1.saving_kept_percent == pytest.approx(100 * (d - mpc) / (d - opt), rel=1e-5)


def test_a_horizon_over_the_whole_mission_is_plans_optimum():
    """The yardstick is plan() on the controller's grid (an independent call here), and a
    horizon over the whole mission (80 s, re-planned every 20 s) reaches it within 1e-6."""
    rows = preview_study([stop_and_go()], PARAMS, (20.0, 80.0), step_s=20.0)
    ref = plan(controller_mission(stop_and_go(), 0.5), PARAMS, PlanOptions(max_interval_s=np.inf, tol=None))
    opt = ref.battery_energy_J
    assert rows[-1].horizon == "full mission" and np.isclose(rows[-1].battery_energy_J, opt, rtol=1e-12, atol=0)
    whole = next(r for r in rows if r.horizon_s == 80.0)
    assert abs(whole.battery_energy_J - opt) <= 1e-6 * opt
    _check_ladder(rows, (20.0, 80.0))


def test_cli_writes_table_json_csv_and_figure(tmp_path, capsys):
    m = _csv(tmp_path / "m.csv", stop_and_go())
    out, png = tmp_path / "out", tmp_path / "fig.png"
    # a 1-s control step (the default 0.5 s is the study's, test_study_rows_on_a_short_mission):
    # the outputs are what this test reads, from half the receding-horizon solves
    assert main(["preview", str(m), "--horizons", "2,5", "--step-s", "1",
                 "--params", str(ROOT / "examples" / "cvt-rate-limited.toml"),
                 "--out", str(out), "--plot", str(png), "-q"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and "full mission" in cap.out and "above optimum [%]" in cap.out
    doc = json.loads((out / "preview.json").read_text())
    assert doc["horizons_s"] == [2.0, 5.0] and doc["parameters"]["cvt"]["max_ratio_rate_per_s"] == 0.1
    assert {r["horizon"] for r in doc["rows"]} >= {"2 s", "5 s", "full mission"}
    assert (out / "preview.csv").read_text().startswith("mission,horizon,horizon_s,battery_energy_J")
    assert png.stat().st_size > 1000 and (out / "preview.png").stat().st_size > 1000


@pytest.mark.parametrize("argv, fragment", [
    (["--horizons", "2,x"], "--horizons '2,x'"),
    (["--horizons", "0.3"], "--horizons 0.3: must be at least the step"),   # its own option, not mpc's
    (["--horizons", "2", "--step-s", "3"], "at least the step"),
    (["--plot", "f.txt"], ".txt is not a figure format"),
])
def test_bad_input_exits_2(tmp_path, capsys, argv, fragment):
    m = _csv(tmp_path / "m.csv", stop_and_go())
    rc = main(["preview", str(m), "--out", str(tmp_path / "out"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "out").exists()


@needs_borealtc
@pytest.mark.slow
def test_study_on_a_borealtc_log():
    mission, _ = import_log(BOREALTC / "sandy_loam-pro_08.csv", "time", ["velL", "velR"], terrain="dirt")
    params = load(ROOT / "examples" / "cvt-rate-limited.toml")
    rows = preview_study([mission], params, (2.0, 5.0, 10.0), step_s=0.5)
    _check_ladder(rows, (2.0, 5.0, 10.0))
