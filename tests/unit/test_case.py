"""Case files: every shipped case loads; bad keys, types, tables and inconsistent numerics
are refused with a message naming them; the resolved case round-trips."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from coupling.errors import UserError
from coupling.run.case import load_case
from coupling.run.driver import interval_steps

REPO = Path(__file__).resolve().parents[2]
CASES = sorted(p for p in (REPO / "cases").iterdir() if (p / "case.toml").is_file())


@pytest.mark.parametrize("case_dir", CASES, ids=[p.name for p in CASES])
def test_shipped_cases_load_and_round_trip(case_dir, tmp_path):
    case = load_case(case_dir)
    assert case.injection.overpressure_pa >= 0
    text = case.to_toml()
    (tmp_path / "case.toml").write_text(text)
    again = load_case(tmp_path)
    for table in ("cell", "injection", "numerics", "friction", "gas", "measure", "solver"):
        assert getattr(again, table) == getattr(case, table), table


def _write(tmp_path, text):
    (tmp_path / "case.toml").write_text(text)
    return tmp_path


BASE = """
[cell]
r_in_m = 0.003
r_out_m = 0.02
[injection]
overpressure_pa = 100.0
"""


@pytest.mark.parametrize("extra, message", [
    ("[numerics]\nkn = 1.0", "unknown key 'kn'"),
    ("[numerics]\ndt_s = \"small\"", "key 'dt_s' must be float"),
    ("[numerics]\nsteps_per_coupling = 2.5", "key 'steps_per_coupling' must be int"),
    ("[numerics]\ndt_s = 1e-3", "does not resolve the contact time"),
    ("[numerics]\ncell_size_m = 0.004", "cannot resolve the inlet"),
    ("[numerics]\nmin_steps_per_coupling = 200", "min_steps_per_coupling"),
    ("[friction]\ngamma = -0.1", "gamma must be >= 0"),
    ("[gravity]\ng = 9.81", "unknown table [gravity]"),
    ("[output]\nsnapshot_every_s = 1e-6", "shorter than the shortest coupling interval"),
    ("[engine]\nname = \"lammps3\"", "name must be one of 'liggghts', 'lammps', got 'lammps3'"),
    ("[numerics]\nsolver_rank_share = 1.5", "solver_rank_share must lie in [0.2, 1], got 1.5"),
])
def test_bad_cases_are_refused_by_name(tmp_path, extra, message):
    with pytest.raises(UserError) as exc:
        load_case(_write(tmp_path, BASE + extra))
    assert message in str(exc.value)
    assert "case.toml" in str(exc.value)


def test_the_engine_is_liggghts_unless_the_case_names_lammps(tmp_path):
    assert load_case(_write(tmp_path, BASE)).engine.name == "liggghts"
    case = load_case(_write(tmp_path, BASE + '[engine]\nname = "lammps"\n'))
    assert case.engine.name == "lammps" and 'name = "lammps"' in case.to_toml()


def test_missing_required_parts(tmp_path):
    with pytest.raises(UserError, match=r"missing table \[injection\]"):
        load_case(_write(tmp_path, "[cell]\nr_out_m = 0.02\n"))
    with pytest.raises(UserError, match="missing required key 'overpressure_pa'"):
        load_case(_write(tmp_path, "[cell]\nr_out_m = 0.02\n[injection]\nduration_s = 0.1\n"))
    with pytest.raises(UserError, match="case file not found"):
        load_case(tmp_path / "nowhere")


def test_overrides_apply_on_top_of_the_file(tmp_path):
    case = load_case(_write(tmp_path, BASE), {"numerics": {"kn_N_per_m": 5000.0, "dt_s": 1e-6}})
    assert case.numerics.kn_N_per_m == 5000.0 and case.injection.overpressure_pa == 100.0


def test_the_column_mass_convention():
    case = load_case(REPO / "cases" / "quickstart")
    # m = (2/3) rho_glass d pi r^2 -> LIGGGHTS 2D density (2/3) 2600 kg/m^3 * 1 mm
    assert math.isclose(case.grains.liggghts_density(case.cell.gap_m), 2.0 / 3.0 * 2600 * 1e-3)


def test_interval_steps_bound_the_travel_of_the_fastest_grain():
    nm = load_case(REPO / "cases" / "quickstart").numerics
    h = nm.cell_size_m
    assert interval_steps(nm, h, 0.0) == nm.steps_per_coupling
    for v in (0.01, 0.1, 1.0, 10.0):
        n = interval_steps(nm, h, v)
        assert nm.min_steps_per_coupling <= n <= nm.steps_per_coupling
        if n > nm.min_steps_per_coupling:
            assert v * n * nm.dt_s <= nm.max_travel_per_coupling * h * (1 + 1e-12)
    assert interval_steps(nm, h, 1e3) == nm.min_steps_per_coupling


# --- issue 12: the checks behind the one-line errors (command lines: tests/integration/test_bad_input.py)

TINY = REPO / "tests" / "integration" / "cases" / "tiny" / "case.toml"


def test_an_optional_string_refuses_a_number():
    from coupling.config import from_table
    from coupling.run.case import InjectionParams
    with pytest.raises(UserError, match=r"\[injection\]: key 'packing_dir' must be str or absent, got 5"):
        from_table(InjectionParams, {"overpressure_pa": 10.0, "packing_dir": 5}, "case.toml [injection]")
    assert from_table(InjectionParams, {"overpressure_pa": 10.0, "packing_dir": "p"}, "x").packing_dir == "p"


@pytest.mark.parametrize("blob", [bytes(range(256)), b"[cell]\n# caf\xe9\n", b"\x89PNG\r\n\x1a\n\0\0"],
                         ids=["binary", "latin-1", "png"])
def test_a_file_that_is_not_utf8_is_not_valid_toml(tmp_path, blob):
    from coupling.config import read_toml
    p = tmp_path / "case.toml"
    p.write_bytes(blob)
    with pytest.raises(UserError, match="not valid TOML: not UTF-8 text"):
        read_toml(p)


def test_prepare_refuses_the_unknown_tables_run_refuses():
    from coupling.config import CASE_TABLES
    from coupling.run.case import TABLES
    assert tuple(TABLES) == CASE_TABLES


def test_prepare_refuses_an_unknown_table(tmp_path):
    from coupling.prepare.params import load_case as load_prepare_case
    p = tmp_path / "case.toml"
    p.write_text(TINY.read_text() + "\n[pakcing]\nseed = 2\n")
    with pytest.raises(UserError, match=r"unknown table \[pakcing\]"):
        load_prepare_case(p)
    p.write_text(TINY.read_text() + "\n[solver]\n")             # a table of another stage: fine
    load_prepare_case(p)


def test_a_grid_beyond_the_memory_is_refused_with_a_size_that_fits(monkeypatch):
    from coupling.run import case as case_module
    monkeypatch.setattr(case_module, "physical_memory_bytes", lambda: 4 * 2**30)
    with pytest.raises(UserError, match=r"cell_size_m=2e-06 m makes a pressure grid of \d+ x \d+ cells") as info:
        load_case(TINY, {"numerics": {"cell_size_m": 2e-6}})
    suggested = float(str(info.value).rsplit(">= ", 1)[1])
    load_case(TINY, {"numerics": {"cell_size_m": suggested}})          # the advice holds


def test_a_damping_the_time_step_cannot_follow_is_refused():
    with pytest.raises(UserError, match=r"gamman_per_s \* dt_s = 4 > 1"):
        load_case(TINY, {"numerics": {"gamman_per_s": 1e6}})
    load_case(TINY, {"numerics": {"gamman_per_s": 2e5}})
