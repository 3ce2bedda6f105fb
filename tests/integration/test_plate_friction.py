"""fix plate_friction on the real engine libraries, LIGGGHTS and LAMMPS (each test that
takes ``engine`` runs on both: conftest.py): static friction, sliding friction, Janssen
screening (paper eq. 1, 5, 6) and bad input.

Units SI. A grain of diameter 1 mm has the column mass m = (2/3) rho_glass d pi r^2 and
the weight-only friction bound B = gamma m g (eq. 1 with P_par = 0).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from dem import GAP_M, REPO, by_id, grain_mass, layer_script, open_scene

G = 9.81
GAMMA = 0.25
R = 0.5e-3
M = float(grain_mass(R))
B_WEIGHT = GAMMA * M * G


def single_grain(tmp_path, engine, **kw):
    return open_scene(tmp_path, [0.0], [0.0], R, dt_s=5e-6, engine=engine, **kw)


def run_script(engine, script, tmp_path):
    """``heleshaw ENGINE SCRIPT`` in a child process (an input error ends the process)."""
    return subprocess.run([sys.executable, "-m", "coupling.cli", engine, str(script)],
                          capture_output=True, text=True, errors="replace", cwd=tmp_path, timeout=120)


def test_grain_below_bound_does_not_move_in_1e5_steps(tmp_path, engine):
    with single_grain(tmp_path, engine) as lmp:
        f = lmp.external_forces("drag")
        f[:] = 0.0
        # 0.999 of the bound, oblique, so both components are exercised
        load = 0.999 * B_WEIGHT * np.array([0.6, 0.8])
        f[0, :2] = load
        lmp.command("run 100000")
        assert np.all(lmp.x[0] == 0.0), lmp.x[0]          # not one ulp of creep
        assert np.all(lmp.v[0] == 0.0), lmp.v[0]
        assert lmp.fix_scalar("fric") == 0.0               # nobody sliding
        out = lmp.fix_peratom("fric")
        np.testing.assert_array_equal(out[0, 1:3], -load)  # friction = -load, exactly
        np.testing.assert_allclose(out[0, 3], B_WEIGHT, rtol=1e-12)


def test_grain_above_bound_accelerates_at_expected_rate(tmp_path, engine):
    dt, n = 5e-6, 4000
    with single_grain(tmp_path, engine) as lmp:
        f = lmp.external_forces("drag")
        f[:] = 0.0
        f[0, 0] = 3.0 * B_WEIGHT
        lmp.command(f"run {n}")
        a = (3.0 * B_WEIGHT - B_WEIGHT) / M            # = 2 gamma g
        t = n * dt
        np.testing.assert_allclose(lmp.v[0, 0], a * t, rtol=1e-9)
        np.testing.assert_allclose(lmp.x[0, 0], 0.5 * a * t * t, rtol=1e-9)
        assert lmp.v[0, 1] == 0.0
        assert lmp.fix_scalar("fric") == 1.0


def test_sliding_grain_decelerates_at_gamma_g_and_stops_where_theory_says(tmp_path, engine):
    dt, v0 = 5e-6, 0.1
    t_stop = v0 / (GAMMA * G)                 # 40.8 ms
    d_stop = v0 ** 2 / (2 * GAMMA * G)        # 2.039 mm
    with single_grain(tmp_path, engine) as lmp:
        lmp.external_forces("drag")[:] = 0.0
        lmp.command(f"velocity all set {v0} 0 0 units box")
        n_half = int(0.5 * t_stop / dt)
        lmp.command(f"run {n_half}")
        # halfway in time: v = v0/2 exactly up to one step of deceleration
        assert abs(lmp.v[0, 0] - (v0 - GAMMA * G * n_half * dt)) < 1e-12 + GAMMA * G * dt
        vx = []
        for _ in range(60):
            lmp.command("run 100 pre no post no")
            vx.append(lmp.v[0, 0])
        vx = np.array(vx)
        assert np.all(vx >= 0.0), "friction reversed the grain"
        assert vx[-1] == 0.0 and lmp.fix_scalar("fric") == 0.0
        stopped = np.nonzero(vx == 0.0)[0][0]
        assert np.all(vx[stopped:] == 0.0)
        # stopping point: continuous-time answer within one step's travel
        assert abs(lmp.x[0, 0] - d_stop) < v0 * dt + 1e-9, (lmp.x[0, 0], d_stop)
        assert abs(lmp.x[0, 1]) == 0.0


@pytest.mark.parametrize("every, volume", [(1, "column"), (4, "column"), (1, "sphere")])
def test_janssen_screening_along_a_loaded_chain(tmp_path, every, volume, engine):
    """A line of grains pushed at one end against a fixed grain: with the friction fully
    mobilised, eq. (1) with the stress of eq. (6) makes the contact force decay as
    exp(-x/L). Continuum: L = 2 d / (gamma lambda) (P_par = sigma_xx/2 in a line);
    discrete, per grain of diameter 2r: F_k+1/F_k = (1-q)/(1+q), q = gamma lambda r/(2d).
    With ``volume sphere`` (V_a = 4/3 pi r^3 instead of pi r^2 d) the stress friction is
    3 d / (4 r) = 1.5 times larger here: q and 1/L scale by that factor."""
    n, lam = 41, 1.0
    x = np.arange(n) * 2 * R
    types = np.ones(n, int)
    types[-1] = 2                                   # the anchor
    kn, F0 = 2000.0, 2e-3                           # overlaps ~1e-6 m = 1e-3 d
    with open_scene(tmp_path, x, np.zeros(n), R, types, kn_N_per_m=kn, gamman_per_s=2e4,
                    dt_s=2e-6, gravity_m_s2=0.0, engine=engine, **{"lambda": lam}) as lmp:
        lmp.commands(f"""
            group head id 1
            variable push equal ramp(0.0,{F0})
            fix push head addforce v_push 0.0 0.0
            unfix fric
            fix fric mobile plate_friction gamma {GAMMA} lambda {lam} gap {GAP_M} gravity 0.0 every {every} volume {volume}
            unfix integ
            fix integ mobile nve/sphere
        """)
        lmp.external_forces("drag")[:] = 0.0
        lmp.command("run 60000")                    # quasi-static ramp to F0 over 0.12 s
        xs = by_id(lmp, lmp.x[:, 0])
    gapc = np.diff(xs)
    force = kn * (2 * R - gapc)                      # contact forces k, k+1
    xc = 0.5 * (xs[1:] + xs[:-1]) - xs[0]
    sel = slice(2, 30)                               # interior contacts with force >> noise
    slope, _ = np.polyfit(xc[sel], np.log(force[sel]), 1)
    L_fit = -1.0 / slope
    factor = 3 * GAP_M / (4 * R) if volume == "sphere" else 1.0
    q = factor * GAMMA * lam * R / (2 * GAP_M)
    L_discrete = -2 * R / np.log((1 - q) / (1 + q))
    L_continuum = 2 * GAP_M / (factor * GAMMA * lam)
    # measured here: L_fit = 7.98961 mm, L_discrete = 7.98957 mm, L_continuum = 8 mm
    assert abs(L_fit / L_discrete - 1) < 1e-3, (L_fit, L_discrete)
    assert abs(L_fit / L_continuum - 1) < 5e-3, (L_fit, L_continuum)


def test_the_default_stress_has_the_bits_of_a_user_compute(tmp_path, engine):
    """Without keyword stress the fix reads its contact stress from the pair style's per-atom
    virial directly (newton off, pair_virial_direct); with ``stress ID`` it goes through the
    named compute stress/atom. The two must give the same bits: P_par of every grain and the
    sliding count of 256 grains jammed by a pull toward 4 frozen grains, over 3000 steps."""
    from dem import jittered_lattice
    x, y, r = jittered_lattice(16, 4321)
    types = np.ones(x.size, int)
    types[np.argsort(x * x + y * y)[:4]] = 2
    compute = {"liggghts": "stress/atom pair", "lammps": "stress/atom NULL pair"}[engine]
    fric = f"fix fric mobile plate_friction gamma {GAMMA} lambda 1.0 gap {GAP_M}"
    results = []
    for variant in ("default", "compute"):
        sub = tmp_path / variant
        sub.mkdir()
        with open_scene(sub, x, y, r, types, box=(-0.015, 0.015, -0.015, 0.015), kn_N_per_m=1000.0,
                        gamman_per_s=5e3, dt_s=5e-6, engine=engine) as lmp:
            # the script's fix fric replaced in place (its place in the fix list kept)
            lmp.commands([fric] if variant == "default" else [f"compute mine all {compute}", fric + " stress mine"])
            ids = lmp.id - 1
            f = lmp.external_forces("drag")
            f[:, :] = 0.0
            f[:, 0] = -1e-2 * x[ids]
            f[:, 1] = -1e-2 * y[ids]
            lmp.command("run 3000")
            results.append((by_id(lmp, lmp.fix_peratom("fric")[:, 0]), lmp.fix_scalar("fric")))
    (p_default, n_default), (p_compute, n_compute) = results
    assert np.count_nonzero(p_default > 0) > 120     # a jammed packing: half the grains under stress
    np.testing.assert_array_equal(p_default, p_compute)
    assert n_default == n_compute


@pytest.mark.parametrize("args, message", [
    ("gamma -0.1 lambda 1 gap 0.001", "'gamma' must be >= 0"),
    ("gamma 0.25 lambda 1", "missing required keyword 'gap'"),
    ("gamma 0.25 lambda 1 gap 0.001 colour red", "unknown keyword 'colour'"),
    ("gamma 0.25 lambda 1 gap 0", "'gap' must be > 0"),
    ("gamma abc lambda 1 gap 0.001", "value of 'gamma' must be a number"),
    ("gamma 0.25 lambda 1 gap", "keyword 'gap' needs a value"),
    ("gamma 0.25 lambda 1 gap 0.001 every 0", "'every' must be an integer >= 1"),
    ("gamma 0.25 lambda 1 gap 0.001 volume cube", "'volume' must be column or sphere"),
    # issue 12, item 7: strict numbers (strtod alone reads 0x10 as 16) and no repeated keyword
    ("gamma 0x10 lambda 1 gap 0.001", "value of 'gamma' must be a number (decimal), got '0x10'"),
    ("gamma 0.25 lambda inf gap 0.001", "value of 'lambda' must be a number (decimal), got 'inf'"),
    ("gamma 0.25 lambda 1 gap 1e-3x", "value of 'gap' must be a number (decimal), got '1e-3x'"),
    ("gamma 0.25 lambda 1 gap 0.001 every 0x10", "'every' must be an integer >= 1, got '0x10'"),
    ("gamma 0.25 lambda 1 gap 0.001 gamma 0.5", "keyword 'gamma' given twice"),
])
def test_bad_arguments_give_an_engine_error_naming_them(tmp_path, args, message, engine):
    script = tmp_path / "bad.in"
    script.write_text(f"""
units si
dimension 2
atom_style sphere
boundary f f p
region box block -0.01 0.01 -0.01 0.01 -0.001 0.001 units box
create_box 1 box
fix fric all plate_friction {args}
""")
    proc = run_script(engine, script, tmp_path)
    assert proc.returncode != 0
    out = proc.stdout + proc.stderr
    assert "ERROR: Fix plate_friction (id fric)" in out and message in out, out


def test_fix_order_is_enforced(tmp_path, engine):
    with open_scene(tmp_path, [0.0], [0.0], R, engine=engine):   # writes scene.data
        pass
    script = tmp_path / "order.in"
    script.write_text(f"""
variable data_file string {tmp_path / 'scene.data'}
include {layer_script(engine)}
fix late mobile addforce 1e-6 0 0
run 1
""")
    proc = run_script(engine, script, tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "fix 'late' (style addforce) is defined after it" in out, out


@pytest.mark.parametrize("units, gravity, error", [
    ("cgs", "", "the default gravity 9.81 is in m/s^2 (units si), but the units are 'cgs': give keyword gravity"),
    ("cgs", "gravity 981.0", None),
    ("si", "", None),
])
def test_default_gravity_needs_units_si(tmp_path, units, gravity, error, engine):
    """Without keyword gravity the fix uses 9.81, m/s^2: with other units it stops at the
    start of the run instead of bounding the friction with a weight off by the unit factor."""
    with open_scene(tmp_path, [0.0], [0.0], R, engine=engine):   # writes scene.data
        pass
    layer = layer_script(engine).read_text()
    for old, new in (("units           si", f"units           {units}"), ("gravity ${gravity_m_s2} ", gravity + " ")):
        assert layer.count(old) == 1, old
        layer = layer.replace(old, new)
    script = tmp_path / "units.in"
    script.write_text(f"variable data_file string {tmp_path / 'scene.data'}\n{layer}\nrun 1\n")
    proc = run_script(engine, script, tmp_path)
    out = proc.stdout + proc.stderr
    if error is None:
        assert proc.returncode == 0 and "ERROR" not in out, out
    else:
        assert proc.returncode != 0 and "ERROR: Fix plate_friction (id fric)" in out and error in out, out


def test_error_reaches_user_when_screen_is_off(tmp_path, engine):
    code = (
        "from coupling.engine import open_engine\n"
        f"lmp = open_engine({engine!r}, screen=False)\n"
        "lmp.command('units si')\n"
        "lmp.command('this_is_not_a_command 1')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, errors="replace",
                          cwd=tmp_path, timeout=120)
    assert proc.returncode != 0
    assert f"{engine.upper()} ERROR" in proc.stderr and "this_is_not_a_command" in proc.stderr, proc.stderr


@pytest.mark.parametrize("name, env_var, hint", [
    ("liggghts", "HELESHAW_LIGGGHTS_LIBRARY", "apt-get install liggghts"),
    ("lammps", "HELESHAW_LAMMPS_LIBRARY", "apt-get install lammps liblammps-dev"),
])
def test_missing_library_gives_install_hint(tmp_path, name, env_var, hint):
    env = dict(os.environ, **{env_var: str(tmp_path / "nope.so")})
    proc = subprocess.run([sys.executable, "-m", "coupling.cli", name, str(layer_script(name))],
                          capture_output=True, text=True, errors="replace", env=env, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    assert hint in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def _run_scene(tmp_path, nranks, engine="liggghts"):
    out = tmp_path / f"scene_{nranks}.npz"
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = ["mpirun", "-np", str(nranks), sys.executable,
           str(REPO / "tests" / "integration" / "mpi_scene.py"), str(out), "16", engine]
    proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace", env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return np.load(out)


@pytest.mark.mpi
@pytest.mark.parametrize("name", ["liggghts", "lammps"])
def test_same_results_on_one_and_two_ranks(tmp_path, name):
    """8000 steps of a packing jamming under a central pull, split over 2 ranks.

    Identical to round-off: the ranks sum contact forces in another order, and in a
    jamming packing such differences grow chaotically (measured here: 2e-15 m after
    8000 steps, 6e-8 m after 9000), as in any DEM code; the state compared here is the
    last one before that growth, with 25 grains stuck, 375 sliding, 329 under stress."""
    one, two = _run_scene(tmp_path, 1, name), _run_scene(tmp_path, 2, name)
    assert one["id"].size == two["id"].size == 400
    # grains pressed together: stresses and both friction states present
    assert np.count_nonzero(one["fric"][:, 0] > 0.0) > 100
    assert 10 < np.count_nonzero(one["fric"][:, 4] == 0.0) < 390
    # identical up to round-off of a different summation order of contact forces
    np.testing.assert_allclose(two["x"], one["x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(two["v"], one["v"], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(two["fric"][:, 4], one["fric"][:, 4])
    assert float(two["n_sliding"]) == float(one["n_sliding"])
