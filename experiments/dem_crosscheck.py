"""granjax against LAMMPS from one LAMMPS-compacted state.

Both codes start from the same packing of the paper's scene (676 disks, 468 of d = 1.0 and 208
of d = 1.5, periodic cell, compacted frictionless by the LAMMPS peer to p = 2e-4 kn) and shear
it with the same contact law (gran/hooke/history: kn, kt = kn, mu = 0.5, normal and tangential
dashpots with granjax's damping ratio, per type pair in LAMMPS, ``limit_damping``), the same
dt = 0.05 sqrt(m_min / kn) and the same cell: an isochoric biaxial compression
Lx_k = Lx0 (1 - k inc), Ly_k = Ly0 Lx0 / Lx_k (granjax's "biaxial" control with servo gain 0; in
LAMMPS ``fix deform ... variable ... remap x``, ``tests/data/lammps_xcheck/xcheck.in``). The
peer's y servo is left out: LAMMPS's ``fix deform/pressure`` and granjax's filtered servo are
different controllers, so they cannot agree step for step.

Steps:

1. the peer's ``gen_init.py`` (seed ``--seed``) and ``prep.in`` (frictionless isotropic
   compaction) -> ``compacted.restart``; ``write_dump`` -> ``start.dump`` (17 digits);
2. ``start.data`` from ``start.dump`` (same doubles), then ``xcheck.in`` for ``--steps`` steps
   on one rank, and (``--mpi``) on two ranks: the two LAMMPS runs differ only in summation order,
   so their difference measures round-off growth in this chaotic packing;
3. granjax from ``start.dump`` (:func:`granjax.dem.lammps.assemblies_from_lammps`), the same
   horizon, recording the stress every ``--record`` steps and the state at LAMMPS's dump steps;
   and granjax from the same state with every position moved by one ulp (granjax's own
   round-off growth);
4. the comparison: relative stress difference against step (``|sigma_a - sigma_b| / p0``, each
   component), per-disk positions, velocities, spins, forces and torques, and the per-contact
   forces of ``compute pair/local`` against the same quantity evaluated on granjax's state
   (:func:`granjax.dem.lammps.pair_local_forces`), each beside the round-off references;
5. ``--write-data``: the small files that ``tests/test_dem_lammps.py`` needs (start state,
   stress every ``--record`` steps, per-atom and per-contact dumps at the horizon, run
   parameters) into ``tests/data/lammps_xcheck/``.

The start is put at rest (velocities and spins zero) and both codes start with zero springs: see
``granjax.dem.lammps`` for why (LAMMPS's setup pass treats a zero spring differently) and for the
one difference of the laws that shows above round-off (LAMMPS projects the spring onto the new
tangent plane every step, granjax turns it), and BENCHMARKS.md for the numbers.

Run (about 1.5 minutes per case on two loaded cores; the three cases of the test data):

    S=experiments/dem_crosscheck.py
    A="--lammps LAMMPS_VENV --mpi --work WORKDIR --out results/dem_crosscheck"
    PYTHONPATH=. python $S $A --write-data --friction 0   --increment 1e-5
    PYTHONPATH=. python $S $A --write-data --friction 0.5 --increment 1e-6 --reuse
    PYTHONPATH=. python $S $A --write-data --friction 0.5 --increment 1e-5 --reuse --stress-only

The Hertz law (``--law hertz``: LAMMPS ``pair_style granular hertz/material E e nu tangential
linear_history kt 0 mu damping tsuji limit_damping``, ``tests/data/lammps_xcheck/
xcheck_hertz.in``; granjax's Hertz law with zeta_n = alpha(e) / (2 sqrt 1.5) and no tangential
dashpot; results/dem_crosscheck/README.md, "Hertz law"):

    PYTHONPATH=. python $S $A --law hertz --modulus 200 --poisson-ratio 0.3 --restitution 0.3 \
        --write-data --friction 0 --increment 1e-5

Prints the stress difference against step beside the round-off references (LAMMPS 1 vs 2
ranks, granjax vs granjax with positions moved by 1 ulp, and with the cell's origin moved by a
quarter cell), the per-disk and per-contact differences at every ``--dump-every`` steps, and on
friction the sign test of the spring lengths; writes ``OUT/<case>/summary.json``.
``--compare-only`` skips LAMMPS and compares granjax with the shipped files of ``--data``.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from granjax import io, lammps  # noqa: E402
from granjax.dem import Scene, cell, driver  # noqa: E402
from granjax.dem import lammps as glmp  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "lammps_xcheck"
PEER = Path(os.environ.get("GRANJAX_PEER", ROOT.parent / "shared" / "peers" / "lammps"))


def crosscheck_scene(start: glmp.LammpsState, increment: float, friction: float = 0.5,
                     hertz: dict | None = None) -> Scene:
    """The scene of the cross-check: the dump's disks, the peer's dt and skin, matched law.

    ``hertz``: None for the linear law (gran/hooke/history), else {"modulus": E, "poisson_ratio":
    nu, "restitution": e} for LAMMPS's ``hertz/material E e nu ... damping tsuji`` with the
    tangential ``linear_history kt 0 mu``: granjax's Hertz law with zeta_n = alpha(e) / (2
    sqrt(1.5)) (:func:`granjax.dem.lammps.tsuji_damping_ratio`) and no tangential dashpot;
    optionally ``"tangential_law": "mindlin"`` (LAMMPS ``tangential mindlin NULL 0 mu``) and
    ``"rolling_friction"``, ``"rolling_stiffness"`` (``rolling sds k_r 0 mu_r``, no rolling
    dashpot); the tangential torque with LAMMPS's lever arm to the contact point."""
    law = {} if hertz is None else glmp.granular_law(
        hertz["modulus"], hertz["poisson_ratio"], hertz["restitution"],
        hertz.get("tangential_law", "linear"), hertz.get("rolling_friction", 0.0),
        hertz.get("rolling_stiffness", 1.0))
    base = Scene(dt_ratio=0.05, increment=increment, servo_gain=0.0, friction=friction,
                 affine_contact_velocity=False, dtype="float64", **law)
    return glmp.scene_for(start, base)


def hertz_of(params: dict) -> dict | None:
    """The ``hertz`` argument of :func:`crosscheck_scene` from the LAMMPS variables (None for
    the linear law)."""
    if "modulus" not in params:
        return None
    out = {"modulus": params["modulus"], "poisson_ratio": params["nu"],
           "restitution": params["restitution"]}
    if params.get("tangential") == "mindlin":
        out["tangential_law"] = "mindlin"
    if "muroll" in params:
        out["rolling_friction"], out["rolling_stiffness"] = params["muroll"], params["kroll"]
    return out


def run_parameters(scene: Scene, box0, steps: int, restitution: float | None = None) -> dict:
    """Every number the LAMMPS input needs, as 17-digit strings, and the granjax boxes
    (``restitution``: the e of LAMMPS's tsuji damping, for the Hertz law)."""
    lx0, ly0 = float(box0[0]), float(box0[1])
    inc = scene.increment
    lx1 = lx0 * (1.0 - 1 * inc)
    ly1 = ly0 * (lx0 / lx1)
    damping = glmp.matched_damping(scene)
    v = {
        "dt": scene.dt(), "kn": scene.normal_stiffness,
        "kt": scene.normal_stiffness * scene.stiffness_ratio, "mu": scene.friction,
        "rho": scene.density, "inc": inc, "lx0": lx0, "ly0": ly0, "lx1": lx1, "ly1": ly1,
        "nsteps": steps,
    }
    for (a, b), (gn, gt) in damping.items():
        v[f"gn{a}{b}"], v[f"gt{a}{b}"] = gn, gt
    if scene.law == "hertz":
        v.update(glmp.granular_variables(scene, restitution))
    return v


def lammps_vars(params: dict) -> list[str]:
    out = []
    for k, x in params.items():
        out += ["-var", k, repr(x) if isinstance(x, float) else str(x)]
    return out


def run_lammps(venv: Path, work: Path, args: list[str], ranks: int = 1, log: str = "log"):
    """Wall seconds of ``venv/bin/lmp ARGS`` in ``work`` (:func:`granjax.lammps.run_lammps`)."""
    return lammps.run_lammps(args, lmp=venv / "bin" / "lmp", cwd=work, ranks=ranks,
                             log=log).wall_s


def prepare_start(venv: Path, work: Path, seed: int, reuse: bool = False) -> Path:
    """Peer compaction (frictionless, to p0) and the compacted state, at rest, as a 17-digit
    dump (``reuse``: keep an existing ``compacted.restart`` of the same seed)."""
    work.mkdir(parents=True, exist_ok=True)
    stamp = work / "seed.txt"
    if not (reuse and (work / "compacted.restart").exists() and stamp.exists()
            and stamp.read_text().strip() == str(seed)):
        for name in ("common.in", "prep.in", "gen_init.py"):
            shutil.copy(PEER / name, work / name)
        subprocess.run([str(venv / "bin" / "python"), "gen_init.py", "--seed", str(seed), "-o",
                        "init.data"], cwd=work, check=True, stdout=subprocess.DEVNULL)
        wall = run_lammps(venv, work, ["-in", "prep.in", "-var", "data", "init.data",
                                       "-var", "restart", "compacted.restart"], log="prep.log")
        stamp.write_text(f"{seed}\n")
        print(f"compaction (LAMMPS, serial): {wall:.1f} s")
    (work / "tostart.in").write_text(
        "units lj\ndimension 2\natom_style sphere\nboundary p p p\n"
        "read_restart compacted.restart\n"
        "velocity all set 0.0 0.0 0.0\nset group all omega 0.0 0.0 0.0\n"
        "write_dump all custom start.dump id type diameter x y vx vy omegaz "
        "modify sort id format float %.17g\n")
    run_lammps(venv, work, ["-in", "tostart.in"], log="tostart.log")
    print(next(ln for ln in (work / "prep.log").read_text().splitlines()
                 if ln.startswith("PREP_END")))
    return work / "start.dump"


def run_lammps_crosscheck(venv: Path, work: Path, start: glmp.LammpsState, params: dict,
                          dump_every: int, ranks: int) -> Path:
    out = work / f"lammps_np{ranks}"
    out.mkdir(parents=True, exist_ok=True)
    lammps.write_state_data_file(out / "start.data", start, density=params["rho"],
                         title="granjax cross-check start (from start.dump)")
    shutil.copy(DATA / ("xcheck_hertz.in" if "modulus" in params else "xcheck.in"),
                out / "xcheck.in")
    wall = run_lammps(venv, out, ["-in", "xcheck.in", "-var", "data", "start.data",
                                  "-var", "dump_every", str(dump_every), *lammps_vars(params)],
                      ranks=ranks, log="xcheck.log")
    print(f"LAMMPS cross-check run, {ranks} rank(s): {wall:.1f} s")
    return out


# -- granjax ------------------------------------------------------------------------------------

_LISTS: dict = {}


def perturbed(start, perturb: str | None):
    """(start, offset): the state with its fractional positions moved by one ulp
    (``"ulp"``) or by a quarter cell (``"shift"``, offset 0.25, to be shifted back), or as
    it is (None)."""
    offset = 0.0
    if perturb == "ulp":
        pos = np.nextafter(start.position, start.position + 1.0)
        start = start._replace(position=pos - np.floor(pos))
    elif perturb == "shift":
        offset = 0.25
        pos = start.position + offset
        start = start._replace(position=pos - np.floor(pos))
    return start, offset

def run_granjax(scene: Scene, start: glmp.LammpsState, params: dict, steps: int, record: int,
                keep_steps=(), perturb: str | None = None):
    """granjax from ``start``: stress every ``record`` steps, states at ``keep_steps``.

    ``perturb``: "ulp" moves every position by one ulp (once); "shift" moves the origin of the
    cell by a quarter cell in x and y (the same physics, but every step's drift s + v dt / L
    rounds differently -- the per-step round-off by which two codes differ); the kept states
    are shifted back.

    Returns (steps (R,), stress (R, 2, 2), box (R, 2), {step: host state dict}, params).
    """
    start, offset = perturbed(start, perturb)
    asm = glmp.assemblies_from_lammps(scene, start, friction=scene.friction,
                                      force_box=(params["lx1"], params["ly1"]),
                                      neighbors=_LISTS.get("start"))
    _LISTS.setdefault("start", asm.state.neighbors)  # one allocation: one compiled chunk
    prm = driver.make_params(scene, friction=asm.friction, normal_stiffness=asm.normal_stiffness,
                             stiffness_ratio=asm.stiffness_ratio, stage="shear")
    eng = driver.engine_for(scene, "biaxial", chunk_length=record,
                            rolling=scene.rolling_friction > 0)
    st = asm.state
    keep = sorted(set(int(k) for k in keep_steps))
    rec_steps, stress, boxes, states = [], [], [], {}

    def grab(state, k):
        states[k] = {f: np.asarray(getattr(state, f)[0]) for f in
                     ("position", "velocity", "spin", "force", "torque", "box", "history",
                      "normal_force", "tangential_force")}
        states[k]["pairs"] = np.asarray(state.neighbors.idx[0]).T
        pos = states[k]["position"] - offset
        states[k]["position"] = pos - np.floor(pos)

    if 0 in keep:
        grab(st, 0)

    def on_chunk(k, state, summary):
        if k % record == 0:
            rec_steps.append(k)
            stress.append(summary.stress[0])
            boxes.append(np.asarray(state.box[0]))
        if k in keep:
            grab(state, k)

    driver.run_until(eng, st, prm, steps, stage="crosscheck", on_chunk=on_chunk,
                     events=list(range(record, steps, record)) + keep)
    return np.array(rec_steps), np.array(stress), np.array(boxes), states, prm


# -- comparison ---------------------------------------------------------------------------------


def load_lammps_stress(path: Path) -> dict[int, np.ndarray]:
    rows = np.loadtxt(path, ndmin=2)
    return {int(r[0]): r[1:] for r in rows}  # step -> pxx pyy pxy lx ly


def stress_difference(steps, stress, lammps_rows: dict, p0: float) -> np.ndarray:
    """max over components of |sigma_granjax - sigma_lammps| / p0, per recorded step.

    LAMMPS's Pxy = sum l_x f_y / A is granjax's stress[1, 0] (sigma_ab = sum f_a l_b / A)."""
    out = []
    for k, s in zip(steps, stress, strict=True):
        pxx, pyy, pxy = lammps_rows[int(k)][:3]
        out.append(max(abs(s[0, 0] - pxx), abs(s[1, 1] - pyy), abs(s[1, 0] - pxy)) / p0)
    return np.array(out)


def lammps_lammps_difference(a: dict, b: dict, steps, p0: float) -> np.ndarray:
    return np.array([np.max(np.abs(a[int(k)][:3] - b[int(k)][:3])) / p0 for k in steps])


def particle_differences(mine: dict, ref: glmp.LammpsState, scale_force: float) -> dict:
    """Per-disk differences at one step (granjax state vs a LAMMPS dump in granjax order)."""
    box = mine["box"]
    ds = mine["position"] - ref.position
    ds = ds - np.round(ds)
    vel = max(float(np.abs(ref.velocity).max()), 1e-300)
    return {
        "position_over_d": float(np.abs(ds * box).max()),
        "velocity_rel": float(np.abs(mine["velocity"] - ref.velocity).max() / vel),
        "spin_rel": float(np.abs(mine["spin"] - ref.spin).max()
                          / max(float(np.abs(ref.spin).max()), 1e-300)),
        "force_over_mean_fn": float(np.abs(mine["force"] - ref.force).max() / scale_force),
        "torque_over_mean_fn_r": float(np.abs(mine["torque"] - ref.torque).max()
                                       / (0.5 * scale_force)),
    }


def granjax_pair_local(scene: Scene, state: dict, params: dict, prm, k: int) -> glmp.PairLocal:
    n = scene.n_disks
    pairs = state["pairs"]
    valid = (pairs[:, 0] < n) & (pairs[:, 1] < n)
    inc, lx0, ly0 = params["inc"], params["lx0"], params["ly0"]
    lx_out = lx0 * (1.0 - (k + 1) * inc)
    out_box = np.array([lx_out, ly0 * lx0 / lx_out])
    return glmp.pair_local_forces(
        state["position"], state["box"], out_box, state["velocity"], state["spin"],
        np.asarray(prm.radius[0]), np.asarray(prm.mass[0]), pairs[valid],
        state["history"][valid], normal_stiffness=params["kn"],
        tangential_stiffness=params["kt"], friction=params["mu"],
        damping=glmp.matched_damping(scene), hertz=hertz_pair_law(scene, params))


def hertz_pair_law(scene: Scene, params: dict):
    """The ``hertz`` argument of :func:`granjax.dem.lammps.pair_local_forces`: ((4/3) E*,
    alpha) for the Hertz law, None for the linear one."""
    if scene.law != "hertz":
        return None
    return (scene.hertz_prefactor() * scene.normal_stiffness,
            glmp.tsuji_alpha(params["restitution"]))


def interior_pairs(atoms_dump: Path, ids: np.ndarray, step: int):
    """LAMMPS's positions (N, 2) in granjax's order and box (2,) at ``step``, to select the pairs
    that LAMMPS computes between two owned atoms at output time.

    ``compute pair/local`` runs after ``fix deform`` has remapped the owned atoms into the new
    box, but the periodic images (ghost atoms) keep the positions of the step's force
    computation until the next communication, so LAMMPS's values for pairs across the periodic
    boundary mix two boxes and are not a state of either code. On one rank a pair is between
    owned atoms when the direct vector between LAMMPS's (unwrapped since the last reneighbor)
    positions is the minimum image; only these pairs are compared contact by contact."""
    bounds, columns, data = lammps.read_dump(atoms_dump, "ATOMS")[step][1:]
    col = {c: k for k, c in enumerate(columns)}
    index = {int(a): k for k, a in enumerate(data[:, col["id"]].astype(np.int64))}
    x = data[[index[int(a)] for a in ids]][:, [col["x"], col["y"]]]
    box = bounds[:2, 1] - bounds[:2, 0]
    return x, box


def contact_differences(a: glmp.PairLocal, b: glmp.PairLocal, scale: float,
                        interior=None) -> dict:
    """Contact sets and force differences (max over contacts, / mean normal force); with
    ``interior`` = (x, box) of :func:`interior_pairs`, only pairs between owned atoms."""
    ka = {tuple(p): k for k, p in enumerate(a.pairs.tolist())}
    kb = {tuple(p): k for k, p in enumerate(b.pairs.tolist())}
    if interior is not None:
        x, box = interior

        def inside(p):
            return bool(np.all(np.abs(x[p[1]] - x[p[0]]) < 0.5 * box))

        ka = {p: k for p, k in ka.items() if inside(p)}
        kb = {p: k for p, k in kb.items() if inside(p)}
    common = sorted(set(ka) & set(kb))
    ia = np.array([ka[p] for p in common], dtype=int)
    ib = np.array([kb[p] for p in common], dtype=int)
    dn = np.abs(a.normal[ia] - b.normal[ib]).max() if common else 0.0
    dsh = np.abs(a.shear[ia] - b.shear[ib]).max() if common else 0.0
    # sticking contacts (|fs| below the cap in a): is b's spring force shorter than a's?
    # LAMMPS projects its stored spring on the new tangent every step (|xi| cos d(theta)),
    # granjax turns it with the contact (|xi| kept), so LAMMPS's should come out shorter.
    mag_a = np.linalg.norm(a.shear[ia], axis=1) if common else np.zeros(0)
    mag_b = np.linalg.norm(b.shear[ib], axis=1) if common else np.zeros(0)
    cap = np.linalg.norm(a.normal[ia], axis=1) if common else np.zeros(0)
    stick = (mag_a > 0) & (mag_a < 0.5 * cap * (1 - 1e-9))
    diff = (mag_b - mag_a)[stick]
    seen = np.abs(diff) > 1e-12 * scale
    return {"contacts_a": len(ka), "contacts_b": len(kb), "only_a": len(set(ka) - set(kb)),
            "only_b": len(set(kb) - set(ka)), "normal_over_mean_fn": float(dn / scale),
            "shear_over_mean_fn": float(dsh / scale),
            "sticking_b_shorter_fraction": float(np.mean(diff[seen] < 0)) if seen.any()
            else None,
            "sticking_median_relative_b_minus_a": float(np.median(diff[seen]
                                                                  / mag_a[stick][seen]))
            if seen.any() else None}


def projection_prediction(scene: Scene, start: glmp.LammpsState, params: dict, steps: int,
                          lmp_dir: Path) -> dict:
    """Predicts LAMMPS's spring deficit from granjax's own trajectory and compares it with the
    observed difference of the spring forces at ``steps`` (a LAMMPS dump step).

    granjax is run step by step; for every contact that sticks throughout, the deficit of a
    spring that is projected onto the new tangent (LAMMPS) rather than turned with the contact
    (granjax) follows D_k = D_{k-1} cos(dtheta_k) + xi_{k-1} (1 - cos(dtheta_k)), dtheta_k the
    turn of the branch vector in step k (no feedback of the deficit on the motion). Returns the
    number of contacts, the correlation of -kt D with |fs_LAMMPS| - |fs_granjax|, their medians
    and the fraction of contacts where LAMMPS's is shorter."""
    asm = glmp.assemblies_from_lammps(scene, start, force_box=(params["lx1"], params["ly1"]))
    prm = driver.make_params(scene, friction=asm.friction, normal_stiffness=asm.normal_stiffness,
                             stiffness_ratio=asm.stiffness_ratio, stage="shear")
    eng = driver.engine_for(scene, "biaxial", chunk_length=1)
    st, n = asm.state, scene.n_disks
    deficit, normal, spring, sticking = {}, {}, {}, {}

    def observe(k, st, summary):
        idx = np.asarray(st.neighbors.idx[0]).T
        xi, ft = np.asarray(st.history[0]), np.asarray(st.tangential_force[0])
        fn, pos, box = np.asarray(st.normal_force[0]), np.asarray(st.position[0]), \
            np.asarray(st.box[0])
        valid = (idx[:, 0] < n) & (idx[:, 1] < n) & (xi != 0)
        d = pos[idx[valid, 1]] - pos[idx[valid, 0]]
        ell = (d - np.round(d)) * box
        unit = ell / np.linalg.norm(ell, axis=1, keepdims=True)
        now = set()
        for p, u, x, f, q in zip(map(tuple, idx[valid].tolist()), unit, xi[valid], ft[valid],
                                 fn[valid], strict=True):
            now.add(p)
            slip = abs(f) >= scene.friction * q * (1 - 1e-12)
            if p in normal and sticking.get(p) and not slip:
                c = float(np.dot(u, normal[p]))
                deficit[p] = deficit[p] * c + spring[p] * (1 - c)
            else:
                deficit[p] = 0.0
            sticking[p] = (p in normal and sticking.get(p, False) or p not in normal) and not slip
            normal[p], spring[p] = u, x
        for p in set(normal) - now:  # opened: history reset in both codes
            for table in (normal, spring, sticking, deficit):
                table.pop(p, None)

    st, _ = driver.run_until(eng, st, prm, steps, stage="crosscheck", on_chunk=observe)
    state = {f: np.asarray(getattr(st, f)[0]) for f in
             ("position", "velocity", "spin", "box", "history")}
    state["pairs"] = np.asarray(st.neighbors.idx[0]).T
    mine = granjax_pair_local(scene, state, params, prm, steps)
    theirs = glmp.read_pair_local(lmp_dir / "pairs.dump", start.ids, steps,
                                  columns=glmp.PEER_PAIR_COLUMNS)
    x, box = interior_pairs(lmp_dir / "atoms.dump", start.ids, steps)
    ka = {tuple(p): k for k, p in enumerate(mine.pairs.tolist())}
    kb = {tuple(p): k for k, p in enumerate(theirs.pairs.tolist())}
    obs, pred = [], []
    for p, k in ka.items():
        if p not in kb or not sticking.get(p) or deficit.get(p, 0.0) == 0.0:
            continue
        if not np.all(np.abs(x[p[1]] - x[p[0]]) < 0.5 * box):
            continue
        mg, ml = np.linalg.norm(mine.shear[k]), np.linalg.norm(theirs.shear[kb[p]])
        if mg < scene.friction * np.linalg.norm(mine.normal[k]) * (1 - 1e-9):
            obs.append(ml - mg)
            pred.append(-params["kt"] * abs(deficit[p]))
    obs, pred = np.array(obs), np.array(pred)
    return {"step": steps, "contacts": int(obs.size),
            "correlation": float(np.corrcoef(obs, pred)[0, 1]),
            "median_observed": float(np.median(obs)), "median_predicted": float(np.median(pred)),
            "lammps_shorter_fraction": float(np.mean(obs < 0))}


def fmt(x: float) -> str:
    return f"{x:.2e}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lammps", type=Path, default=Path("lammps-venv"),
                    help="venv with bin/lmp, bin/mpirun and lib/ (the PyPI lammps[mpi] wheel)")
    ap.add_argument("--work", type=Path, default=Path("runs") / "dem_crosscheck")
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "dem_crosscheck")
    ap.add_argument("--seed", type=int, default=1, help="the peer's gen_init.py seed")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--increment", type=float, default=1e-5)
    ap.add_argument("--friction", type=float, default=0.5)
    ap.add_argument("--dump-every", type=int, default=100)
    ap.add_argument("--record", type=int, default=10, help="granjax stress every N steps")
    ap.add_argument("--mpi", action="store_true", help="also run LAMMPS on 2 MPI ranks")
    ap.add_argument("--reuse", action="store_true",
                    help="keep --work's compacted.restart if it was made with --seed")
    ap.add_argument("--write-data", action="store_true",
                    help="write the test's files into --data")
    ap.add_argument("--predict-projection", type=int, default=0, metavar="STEPS",
                    help="also predict LAMMPS's spring deficit from granjax's trajectory up to "
                         "this dump step and compare it with the observed one")
    ap.add_argument("--stress-only", action="store_true",
                    help="with --write-data: the stress file only (no dumps)")
    ap.add_argument("--compare-only", action="store_true",
                    help="no LAMMPS: compare granjax with the files in --data")
    ap.add_argument("--law", choices=("linear", "hertz"), default="linear",
                    help="linear: gran/hooke/history; hertz: pair_style granular hertz/material "
                         "... damping tsuji, tangential linear_history without dashpot")
    ap.add_argument("--modulus", type=float, default=200.0,
                    help="Hertz: Young's modulus E in kn / d_small")
    ap.add_argument("--poisson-ratio", type=float, default=0.3, help="Hertz: nu")
    ap.add_argument("--restitution", type=float, default=0.3,
                    help="Hertz: LAMMPS tsuji's e (granjax's zeta_n = alpha(e) / (2 sqrt 1.5))")
    ap.add_argument("--tangential-law", choices=("linear", "mindlin"), default="linear",
                    help="Hertz: the tangential law (mindlin: LAMMPS tangential mindlin NULL)")
    ap.add_argument("--rolling-friction", type=float, default=0.0,
                    help="Hertz: rolling resistance mu_r (LAMMPS rolling sds k_r 0 mu_r)")
    ap.add_argument("--rolling-stiffness", type=float, default=1.0, help="k_r / kn")
    a = ap.parse_args(argv)

    hertz = ({"modulus": a.modulus, "poisson_ratio": a.poisson_ratio,
              "restitution": a.restitution, "tangential_law": a.tangential_law,
              "rolling_friction": a.rolling_friction, "rolling_stiffness": a.rolling_stiffness}
             if a.law == "hertz" else None)
    case = case_name(a.friction, a.increment, hertz)
    if a.compare_only:
        start = glmp.read_state(a.data / "start.dump.gz")
        lmp_dir = a.data / case
        params = json.loads((lmp_dir / "run.json").read_text())["lammps_vars"]
        a.steps = int(params["nsteps"])
        dump_steps = [0, a.steps]
        mpi_dir = None
        hertz = hertz_of(params)
    else:
        start_path = prepare_start(a.lammps, a.work, a.seed, reuse=a.reuse)
        start = glmp.read_state(start_path)
    scene = crosscheck_scene(start, a.increment, a.friction, hertz)
    if not a.compare_only:
        params = run_parameters(scene, start.box, a.steps,
                                None if hertz is None else hertz["restitution"])
        lmp_dir = run_lammps_crosscheck(a.lammps, a.work, start, params, a.dump_every, 1)
        mpi_dir = (run_lammps_crosscheck(a.lammps, a.work, start, params, a.dump_every, 2)
                   if a.mpi else None)
        dump_steps = list(range(0, a.steps + 1, a.dump_every))
    p0 = scene.pressure * scene.normal_stiffness

    t0 = time.perf_counter()
    steps, stress, boxes, states, prm = run_granjax(scene, start, params, a.steps, a.record,
                                                    keep_steps=dump_steps)
    wall = time.perf_counter() - t0
    print(f"granjax: {a.steps} steps in {wall:.1f} s (compile included)")
    _, stress_ulp, _, states_ulp, _ = run_granjax(scene, start, params, a.steps, a.record,
                                                  keep_steps=dump_steps, perturb="ulp")
    _, stress_sh, _, states_sh, _ = run_granjax(scene, start, params, a.steps, a.record,
                                                keep_steps=dump_steps, perturb="shift")

    lrows = load_lammps_stress(lmp_dir / ("stress.txt.gz" if a.compare_only else "stress.txt"))
    d_gl = stress_difference(steps, stress, lrows, p0)
    d_gg = np.array([np.max(np.abs(x - y)) / p0 for x, y in zip(stress, stress_ulp,
                                                                  strict=True)])
    d_gs = np.array([np.max(np.abs(x - y)) / p0 for x, y in zip(stress, stress_sh,
                                                                  strict=True)])
    d_ll = (lammps_lammps_difference(lrows, load_lammps_stress(mpi_dir / "stress.txt"), steps, p0)
            if mpi_dir is not None else np.full(steps.size, np.nan))
    box_err = max(abs(b[0] - lrows[int(k)][3]) / b[0] + abs(b[1] - lrows[int(k)][4]) / b[1]
                  for k, b in zip(steps, boxes, strict=True))
    print(f"box sequence: max relative difference {box_err:.1e}")
    s_end = stress[-1]
    print(f"stress at step {a.steps}: s11/p0 {s_end[0, 0] / p0:.6f} s22/p0 {s_end[1, 1] / p0:.6f}"
          f" q/p {float(cell.stress_ratio(s_end)):.6f}")
    print("max |stress difference| / p0: g = granjax, L = LAMMPS (1 rank), L2 = LAMMPS 2 ranks,"
          " g+ulp = granjax with positions moved 1 ulp, g+shift = granjax with the origin moved")
    print("step        g-L      L-L2    g-g+ulp  g-g+shift")
    table = []
    for k, x, y, z, w in zip(steps, d_gl, d_ll, d_gg, d_gs, strict=True):
        table.append({"step": int(k), "granjax_lammps": float(x), "lammps_np1_np2": float(y),
                      "granjax_ulp": float(z), "granjax_shift": float(w)})
        if k in (10, 50, 100, 200, 500, 1000, 1500, 2000) or k == steps[-1]:
            print(f"{int(k):5d}  {fmt(x)}  {fmt(y)}  {fmt(z)}  {fmt(w)}")

    # per-disk and per-contact differences at LAMMPS's dump steps
    mean_fn = float(np.mean(states[0]["normal_force"][states[0]["normal_force"] > 0])) \
        if 0 in states else 2.5e-4
    per_step = []
    ext = ".gz" if a.compare_only else ""
    atoms_dump, pairs_dump = lmp_dir / f"atoms.dump{ext}", lmp_dir / f"pairs.dump{ext}"
    lstates = ({s.timestep: s for s in glmp.read_states(atoms_dump, ids=start.ids)}
               if atoms_dump.exists() else {})
    mstates = ({s.timestep: s for s in glmp.read_states(mpi_dir / "atoms.dump", ids=start.ids)}
               if mpi_dir is not None else {})
    for k in dump_steps:
        if k not in lstates or k not in states:
            continue
        row = {"step": int(k),
               "granjax_lammps": particle_differences(states[k], lstates[k], mean_fn)}
        for name, other in (("granjax_ulp", states_ulp[k]), ("granjax_shift", states_sh[k])):
            row[name] = particle_differences(
                states[k], lstates[k]._replace(
                    position=other["position"], velocity=other["velocity"],
                    spin=other["spin"], force=other["force"], torque=other["torque"]), mean_fn)
        per_step.append(row)
        if k in mstates:
            m = mstates[k]
            mine = {"position": m.position, "velocity": m.velocity, "spin": m.spin,
                    "force": m.force, "torque": m.torque, "box": states[k]["box"]}
            row["lammps_np1_np2"] = particle_differences(mine, lstates[k], mean_fn)
        if scene.tangential_law != "linear" or scene.rolling_friction > 0:
            continue  # pair_local_forces models the linear tangential spring only
        ref = granjax_pair_local(scene, states[k], params, prm, k)
        lpl = glmp.read_pair_local(pairs_dump, start.ids, k, columns=glmp.PEER_PAIR_COLUMNS)
        inner = interior_pairs(atoms_dump, start.ids, k)
        row["contacts_granjax_lammps"] = contact_differences(ref, lpl, mean_fn, inner)
        ulp = granjax_pair_local(scene, states_ulp[k], params, prm, k)
        row["contacts_granjax_ulp"] = contact_differences(ref, ulp, mean_fn, inner)
        sh = granjax_pair_local(scene, states_sh[k], params, prm, k)
        row["contacts_granjax_shift"] = contact_differences(ref, sh, mean_fn, inner)
    print("per contact (interior pairs) and per disk, / mean normal force <fn>; "
          "g = granjax, L = LAMMPS 1 rank, L2 = 2 ranks, g+ = granjax + 1 ulp")
    print("step  contacts g/L  |dfn| g-L  |dfs| g-L  |dfn| g-g+sh  |dfs| g-g+sh  |dF| g-L  "
          "|dF| L-L2  |dF| g-g+sh")
    for r in per_step:
        if "contacts_granjax_lammps" not in r:  # a law without the per-contact model
            print(f"{r['step']:5d}  position g-L {fmt(r['granjax_lammps']['position_over_d'])} "
                  f"(g-g+sh {fmt(r['granjax_shift']['position_over_d'])})  |dF| g-L "
                  f"{fmt(r['granjax_lammps']['force_over_mean_fn'])} (g-g+sh "
                  f"{fmt(r['granjax_shift']['force_over_mean_fn'])})  |dT| g-L "
                  f"{fmt(r['granjax_lammps']['torque_over_mean_fn_r'])} (g-g+sh "
                  f"{fmt(r['granjax_shift']['torque_over_mean_fn_r'])})")
            continue
        c, u = r["contacts_granjax_lammps"], r["contacts_granjax_shift"]
        l2 = r.get("lammps_np1_np2", {}).get("force_over_mean_fn", float("nan"))
        print(f"{r['step']:5d}  {c['contacts_a']:5d}/{c['contacts_b']:<5d}  "
              f"{fmt(c['normal_over_mean_fn'])}  {fmt(c['shear_over_mean_fn'])}  "
              f"{fmt(u['normal_over_mean_fn'])}     {fmt(u['shear_over_mean_fn'])}     "
              f"{fmt(r['granjax_lammps']['force_over_mean_fn'])}  {fmt(l2)}  "
              f"{fmt(r['granjax_shift']['force_over_mean_fn'])}")
    if scene.friction > 0:
        print("sticking contacts, LAMMPS's spring force against granjax's (LAMMPS projects the "
              "spring on the new tangent, granjax turns it): fraction where LAMMPS's is shorter, "
              "median relative difference; the same for granjax+shift against granjax")
        for r in per_step:
            if "contacts_granjax_lammps" not in r:
                continue
            c, u = r["contacts_granjax_lammps"], r["contacts_granjax_shift"]
            if c["sticking_b_shorter_fraction"] is None:
                continue
            print(f"{r['step']:5d}  LAMMPS: {c['sticking_b_shorter_fraction']:.2f} "
                  f"{c['sticking_median_relative_b_minus_a']:+.2e}   granjax+shift: "
                  f"{u['sticking_b_shorter_fraction'] or float('nan'):.2f} "
                  f"{u['sticking_median_relative_b_minus_a'] or float('nan'):+.2e}")

    projection = None
    if (a.predict_projection and not a.compare_only and scene.friction > 0
            and scene.law == "linear"):
        projection = projection_prediction(scene, start, params, a.predict_projection, lmp_dir)
        print(f"spring projection, step {projection['step']}: {projection['contacts']} sticking "
              f"contacts, correlation of predicted and observed deficit "
              f"{projection['correlation']:.2f}, medians {projection['median_predicted']:.2e} "
              f"(predicted) {projection['median_observed']:.2e} (observed), LAMMPS shorter on "
              f"{100 * projection['lammps_shorter_fraction']:.0f} %")
    summary = {
        "scene": json.loads(scene.to_json()), "steps": a.steps, "increment": a.increment,
        "inertial_number": scene.inertial_number(), "mean_normal_force": mean_fn,
        "box_relative_difference": box_err, "stress_vs_step": table, "dumps": per_step,
        "lammps_vars": params, "granjax_wall_s": wall, "spring_projection": projection,
    }
    if not a.compare_only:
        io.atomic_write_json(a.out / case / "summary.json", summary)
        print(f"wrote {a.out / case / 'summary.json'}")
    if a.write_data and not a.compare_only:
        write_test_data(a.data, case, a.work, lmp_dir, params, a.steps, a.record, summary,
                        stress_only=a.stress_only)
    return 0


def case_name(friction: float, increment: float, hertz: dict | None = None) -> str:
    law = "" if hertz is None else (f"hertz_E{hertz['modulus']:g}_nu{hertz['poisson_ratio']:g}"
                                    f"_e{hertz['restitution']:g}_")
    if hertz is not None and hertz.get("tangential_law", "linear") == "mindlin":
        law += "mindlin_"
    if hertz is not None and hertz.get("rolling_friction", 0.0) > 0:
        law += f"roll{hertz['rolling_friction']:g}_"
    return f"{law}mu{friction:g}_inc{increment:g}"


def _gz(path: Path, text: str) -> None:
    # mtime=0: the same text gives the same bytes
    io.atomic_write_bytes(path, gzip.compress(text.encode(), compresslevel=9, mtime=0))


def write_test_data(data: Path, case: str, work: Path, lmp_dir: Path, params: dict, steps: int,
                    record: int, summary: dict, stress_only: bool = False) -> None:
    """The files tests/test_dem_lammps.py reads (gzipped text): the start state (shared by the
    cases), and per case the stress every ``record`` steps and the per-atom and per-contact
    dumps at the last step."""
    out = data / case
    out.mkdir(parents=True, exist_ok=True)
    _gz(data / "start.dump.gz", (work / "start.dump").read_text())
    rows = [ln for ln in (lmp_dir / "stress.txt").read_text().splitlines()
            if ln.strip() and not ln.startswith("#") and int(ln.split()[0]) % record == 0]
    _gz(out / "stress.txt.gz", "# step pxx pyy pxy lx ly (LAMMPS virial stress of the step)\n"
        + "\n".join(rows) + "\n")
    for name in () if stress_only else ("atoms.dump", "pairs.dump"):
        blocks = (lmp_dir / name).read_text().split("ITEM: TIMESTEP")
        last = [b for b in blocks if b.strip() and int(b.split()[0]) == steps]
        _gz(out / f"{name}.gz", "ITEM: TIMESTEP" + last[0])
    info = {"lammps_vars": params, "record": record,
            "lammps_version": "22 Jul 2025 - Update 4 (PyPI lammps[mpi]==2025.7.22.4.0)",
            "measured": {"stress_vs_step": [r for r in summary["stress_vs_step"]
                                            if r["step"] % 100 == 0],
                         "dumps": [r for r in summary["dumps"] if r["step"] == steps]}}
    io.atomic_write_json(out / "run.json", info, indent=1)
    print(f"wrote the test data into {out}")


if __name__ == "__main__":
    raise SystemExit(main())
