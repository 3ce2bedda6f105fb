"""pair_style gran/heleshaw against LIGGGHTS's pair_style gran, with fix plate_friction.

gran/heleshaw is pair_style gran whose own force loop, for the project's frictionless
hooke/stiffness contact, also tallies the in-plane contact stress that fix plate_friction
reads on every step (fix_plate_friction/pair_gran_heleshaw.cpp); with it the project's run
integrates the torque-free frictionless grains with fix nve instead of nve/sphere
(coupling/run/injection.py, integrator_name). Together they must change nothing
but the cost, against pair_style gran with nve/sphere: the same positions, velocities, forces, P_par (the fix's per-atom column 0)
and sliding counts TO THE BIT as pair_style gran (whose stress the fix takes from the per-atom
virial), by atom ID, after each chunk of a jamming run under a central pull with normal
damping and four frozen grains: with newton pair off (its own loop runs), keyword every 3
(its own loop, the stress read every third step), and two set-ups in which LIGGGHTS's loop
must run instead (tangential damping gammat > 0; newton pair on), on 1 rank and on 2. Where
its own loop runs, the deepest overlap it keeps for the run's snapshot check must equal, to
the bit, the one measured from the gathered positions (coupling/run/observe.py).

Run as ``mpirun -np N python test_pair_gran_heleshaw.py OUT.npz`` for the 2-rank case: the
module doubles as the MPI script (see the bottom).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dem import lattice_with_anchors, open_scene, run_on_two_grains, run_two_ranks  # noqa: E402

#: (name, newton pair, tangential damping, every, whether gran/heleshaw's own loop runs)
VARIANTS = [
    ("newton_off", "off", False, 1, 1),
    ("every3", "off", False, 3, 1),
    ("tangential", "off", True, 1, 0),
    ("newton_on", "on", False, 1, 0),
]
CHUNKS = (1500, 400, 400)       # steps; compared after each
STYLES = ("gran", "gran/heleshaw")


def run_style(tmp: Path, style: str, newton: str, tangential: bool, every: int, comm=None,
              integrator: str = "nve/sphere"):
    """Jam the packing with ``pair_style STYLE``; per chunk, by atom ID (rank 0): x, y, vx,
    vy, fx, fy, P_par, and the sliding count; and gran/heleshaw's pair_stress state."""
    x, y, r, types = lattice_with_anchors()  # 256 grains, 4 frozen in the middle
    lines = [f"newton {newton} off"]
    if tangential:
        lines += ["fix m_gt all property/global gammat peratomtypepair 2 2e4 2e4 2e4 2e4",
                  "fix m_cof all property/global coefficientFriction peratomtypepair 2 0.3 0.3 0.3 0.3"]
    lines += [f"fix fric mobile plate_friction gamma 0.25 lambda 1.0 gap 0.001 every {every}"]
    from coupling.run.observe import max_overlap_fraction

    rank = 0 if comm is None else comm.Get_rank()
    out, sliding, overlaps = [], [], []
    with open_scene(tmp, x, y, r, types, box=(-0.015, 0.015, -0.015, 0.015), comm=comm,
                    kn_N_per_m=1000.0, gamman_per_s=5e3, dt_s=5e-6, pair_style=style,
                    integrator=integrator) as lmp:
        lmp.commands(lines)
        for k, steps in enumerate(CHUNKS):
            ids = lmp.id - 1
            f = lmp.external_forces("drag")
            f[:, :] = 0.0
            f[:, 0] = -1e-2 * x[ids]
            f[:, 1] = -1e-2 * y[ids]
            lmp.command(f"run {steps}" if k == 0 else f"run {steps} pre no post no")
            cols = np.column_stack([lmp.x[:, 0], lmp.x[:, 1], lmp.v[:, 0], lmp.v[:, 1], lmp.f[:, 0],
                                    lmp.f[:, 1], lmp.fix_peratom("fric")[:, 0]])
            kept = lmp.max_overlap_fraction()
            local = (lmp.id.copy(), cols.copy(), lmp.radius.copy(), kept)
            parts = [local] if comm is None else comm.gather(local, root=0)
            if rank == 0:
                ids_all = np.concatenate([p[0] for p in parts])
                c_all = np.concatenate([p[1] for p in parts])
                r_all = np.concatenate([p[2] for p in parts])
                out.append(c_all[np.argsort(ids_all)])
                kept_all = [p[3] for p in parts]
                overlaps.append([np.nan if None in kept_all else max(kept_all),
                                 max_overlap_fraction(c_all[:, 0], c_all[:, 1], r_all)])
            sliding.append(lmp.fix_scalar("fric"))
        state, _why = lmp.pair_stress()
    if rank != 0:
        return None, np.array(sliding), state, None
    return np.array(out), np.array(sliding), state, np.array(overlaps)


def run_all(tmp: Path, comm=None) -> dict:
    res = {}
    for name, newton, tangential, every, _fast in VARIANTS:
        for style in STYLES:
            key = f"{name}_{style.replace('/', '_')}"
            sub = tmp / key
            if comm is None or comm.Get_rank() == 0:
                sub.mkdir(parents=True, exist_ok=True)
            if comm is not None:
                comm.Barrier()
            # the reference: LIGGGHTS's pair gran and nve/sphere; gran/heleshaw with nve where the
            # contacts exert no torque (the project's frictionless case), else nve/sphere
            integrator = "nve" if style == "gran/heleshaw" and not tangential else "nve/sphere"
            cols, sliding, state, overlaps = run_style(sub, style, newton, tangential, every, comm, integrator)
            res[key] = cols
            res[key + "_sliding"] = sliding
            res[key + "_state"] = np.array(state)
            res[key + "_overlaps"] = overlaps
    return res


def check(res: dict) -> None:
    for name, _newton, _tangential, _every, fast in VARIANTS:
        ref, new = res[f"{name}_gran"], res[f"{name}_gran_heleshaw"]
        assert int(res[f"{name}_gran_state"]) == -1, name
        assert int(res[f"{name}_gran_heleshaw_state"]) == fast, name
        # a jammed, moving packing: most grains are under stress, and they moved
        assert np.count_nonzero(ref[-1][:, 6] > 0.0) > 150, name
        assert np.abs(ref[-1][:, 2:4]).max() > 0.0, name
        np.testing.assert_array_equal(new, ref, err_msg=name)
        np.testing.assert_array_equal(res[f"{name}_gran_heleshaw_sliding"], res[f"{name}_gran_sliding"],
                                      err_msg=name)
        kept, measured = res[f"{name}_gran_heleshaw_overlaps"].T
        assert np.all(measured > 1e-3), name          # the pull presses the grains together
        if fast:      # the loop's deepest overlap is the positions' one, to the bit
            np.testing.assert_array_equal(kept, measured, err_msg=name)
        else:         # LIGGGHTS's loop keeps none
            assert np.all(np.isnan(kept)), name
        assert np.all(np.isnan(res[f"{name}_gran_overlaps"][:, 0])), name


def test_gran_heleshaw_equals_gran_one_rank(tmp_path):
    check(run_all(tmp_path))


@pytest.mark.mpi
def test_gran_heleshaw_equals_gran_two_ranks(tmp_path):
    check(run_two_ranks(Path(__file__).resolve(), tmp_path / "two.npz"))


def test_gran_heleshaw_refuses_a_contact_history(tmp_path):
    """LIGGGHTS's contact-history classes find their pair style by the name gran: with a
    history model gran/heleshaw stops with a message that says to use pair_style gran (a
    crash before the check)."""
    proc = run_on_two_grains(tmp_path, "pair_style gran/heleshaw model hooke/stiffness tangential history\n"
                                       "pair_coeff * *\nrun 1")
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "gran/heleshaw does not support: use pair_style gran" in out, out


if __name__ == "__main__":                 # the MPI script of the 2-rank test
    from mpi4py import MPI

    world = MPI.COMM_WORLD
    tmp = Path(world.bcast(tempfile.mkdtemp() if world.rank == 0 else None, root=0))
    results = run_all(tmp, world)
    if world.rank == 0:
        np.savez(sys.argv[1], **results)
