"""fix plate_friction's own contact virial (``stress own``) against compute stress/atom.

By default (no keyword ``stress``) the fix creates its own ``compute stress/atom ... pair``,
which makes the pair style tally the per-atom virial; ``stress ID`` names a user's compute
instead. With ``stress own`` the fix accumulates the per-atom pair virial -(1/2) r_ij . F_ij
(xx, yy) itself, in a pass over the granular pair style's neighbour list, re-evaluating the
contact force of ``pair_style gran model hooke/stiffness tangential no_history``: an
independent check of the compute's numbers. Both must give the same P_par (per-atom output
column 1) to rtol 1e-10 (in practice to the bit), on the same jamming packing, with newton
pair off (the project's setting) and on (ghost sums by reverse communication), with a
tangential damping force (gammat > 0, Coulomb-capped) or without, with ``every 1`` and
``every 3``, on 1 rank and on 2 ranks. For the first variant a user's compute (``stress
ID``) is run too and must give the default's numbers to the bit.

Run as ``mpirun -np N python test_fix_own_virial.py OUT.npz`` for the 2-rank case: the
module doubles as the MPI script (see the bottom).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dem import lattice_with_anchors, open_scene, run_on_two_grains, run_two_ranks  # noqa: E402

#: (name, newton pair, tangential damping, every)
VARIANTS = [
    ("newton_off", "off", False, 1),
    ("newton_on", "on", False, 1),
    ("tangential", "off", True, 1),
    ("tangential_newton_on", "on", True, 1),
    ("every3", "off", False, 3),
]
CHUNKS = (2000, 500, 500)       # steps; P_par compared after each
RTOL = 1e-10


def run_path(tmp: Path, path: str, newton: str, tangential: bool, every: int, comm=None):
    """Jam the packing under a central pull with fix plate_friction taking its stress
    from ``path``: "default" (no keyword stress: the fix's own compute stress/atom),
    "own" (``stress own``) or "compute" (``stress ID`` of a user's compute); P_par by
    atom ID after each chunk (rank 0)."""
    x, y, r, types = lattice_with_anchors()  # 256 grains, 4 frozen in the middle
    fric = f"fix fric mobile plate_friction gamma 0.25 lambda 1.0 gap 0.001 every {every}"
    lines = [f"newton {newton} off"]
    if tangential:
        # tangential velocity damping, capped by Coulomb at mu |F_n|: exercises F_t and
        # the rotation terms (omega) of the relative velocity
        lines += ["fix m_gt all property/global gammat peratomtypepair 2 2e4 2e4 2e4 2e4",
                  "fix m_cof all property/global coefficientFriction peratomtypepair 2 0.3 0.3 0.3 0.3"]
    # each replaces the script's fix fric, in place
    if path == "compute":
        lines += ["compute sfric all stress/atom pair", fric + " stress sfric"]
    elif path == "own":
        lines += [fric + " stress own"]
    else:
        lines += [fric]
    rank = 0 if comm is None else comm.Get_rank()
    out, sliding = [], []
    with open_scene(tmp, x, y, r, types, box=(-0.015, 0.015, -0.015, 0.015), comm=comm,
                    kn_N_per_m=1000.0, gamman_per_s=5e3, dt_s=5e-6) as lmp:
        lmp.commands(lines)
        for k, steps in enumerate(CHUNKS):
            ids = lmp.id - 1
            f = lmp.external_forces("drag")
            f[:, :] = 0.0
            f[:, 0] = -1e-2 * x[ids]
            f[:, 1] = -1e-2 * y[ids]
            lmp.command(f"run {steps}" if k == 0 else f"run {steps} pre no post no")
            local = (lmp.id.copy(), lmp.fix_peratom("fric")[:, 0].copy())
            parts = [local] if comm is None else comm.gather(local, root=0)
            if rank == 0:
                ids_all = np.concatenate([p[0] for p in parts])
                p_all = np.concatenate([p[1] for p in parts])
                out.append(p_all[np.argsort(ids_all)])
            sliding.append(lmp.fix_scalar("fric"))
    return np.array(out) if rank == 0 else None, np.array(sliding)


def run_all(tmp: Path, comm=None) -> dict:
    res = {}
    for iv, (name, newton, tangential, every) in enumerate(VARIANTS):
        for path in ("own", "default") + (("compute",) if iv == 0 else ()):
            sub = tmp / f"{name}_{path}"
            if comm is None or comm.Get_rank() == 0:
                sub.mkdir(parents=True, exist_ok=True)
            if comm is not None:
                comm.Barrier()
            p, s = run_path(sub, path, newton, tangential, every, comm)
            res[f"{name}_{path}"] = p
            res[f"{name}_{path}_sliding"] = s
    return res


def check(res: dict) -> None:
    for iv, (name, *_) in enumerate(VARIANTS):
        own, ref = res[f"{name}_own"], res[f"{name}_default"]
        # a jammed packing: most mobile grains are under stress at the end
        assert np.count_nonzero(ref[-1] > 0.0) > 150, name
        scale = np.abs(ref).max()
        np.testing.assert_allclose(own, ref, rtol=RTOL, atol=RTOL * scale, err_msg=name)
        np.testing.assert_array_equal(res[f"{name}_own_sliding"], res[f"{name}_default_sliding"],
                                      err_msg=name)
        if iv == 0:     # stress ID of a user's compute against the default (newton off: Pair::vatom read
            # directly, without the compute): the same bits
            np.testing.assert_array_equal(res[f"{name}_compute"], ref, err_msg=name)
            np.testing.assert_array_equal(res[f"{name}_compute_sliding"], res[f"{name}_default_sliding"],
                                          err_msg=name)


def test_own_virial_equals_compute_stress_atom_one_rank(tmp_path):
    check(run_all(tmp_path))


@pytest.mark.mpi
def test_own_virial_equals_compute_stress_atom_two_ranks(tmp_path):
    check(run_two_ranks(Path(__file__).resolve(), tmp_path / "two.npz"))


def _other_model(tmp_path: Path, fric_line: str) -> subprocess.CompletedProcess:
    """One step of two grains with pair_style gran model hertz tangential history and
    ``fric_line`` (if not empty) replacing the layer script's fix fric."""
    return run_on_two_grains(tmp_path, f"""fix m_Y all property/global youngsModulus peratomtype 1e7 1e7
fix m_nu all property/global poissonsRatio peratomtype 0.3 0.3
fix m_e all property/global coefficientRestitution peratomtypepair 2 0.5 0.5 0.5 0.5
pair_style gran model hertz tangential history
pair_coeff * *
{fric_line}
run 1""")


def test_own_virial_refuses_another_contact_model(tmp_path):
    """The own force law is that of hooke/stiffness + no_history: with ``stress own``
    another model is an error that points to the compute path, not a silently wrong
    stress."""
    proc = _other_model(tmp_path, "fix fric mobile plate_friction gamma 0.25 lambda 1.0 gap 0.001 stress own")
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "ERROR: Fix plate_friction (id fric)" in out \
        and "'stress own' computes the contact stress itself only" in out \
        and "use keyword 'stress ID'" in out, out


def test_default_stress_accepts_another_contact_model(tmp_path):
    """Without keyword stress the fix's compute stress/atom works with any contact model:
    hertz/history runs (the contact-model check is for ``stress own`` only)."""
    proc = _other_model(tmp_path, "")
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "ERROR" not in out, out


if __name__ == "__main__":                 # the MPI script of the 2-rank test
    from mpi4py import MPI

    world = MPI.COMM_WORLD
    tmp = Path(world.bcast(tempfile.mkdtemp() if world.rank == 0 else None, root=0))
    results = run_all(tmp, world)
    if world.rank == 0:
        np.savez(sys.argv[1], **results)
