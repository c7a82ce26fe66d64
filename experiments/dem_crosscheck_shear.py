"""granjax against LAMMPS in simple shear, from one LAMMPS-compacted state.

The simple-shear twin of ``experiments/dem_crosscheck.py`` (read its docstring first): the
same start (the peer's frictionless compaction of the paper's scene, put at rest,
``tests/data/lammps_xcheck/start.dump.gz``, written as a LAMMPS data file with the same
doubles and read by LAMMPS), the same law (gran/hooke/history with granjax's damping ratio per
type pair, ``limit_damping``, ``fix nve/sphere disc``, dt = 0.05 t_c), and the cell sheared
by ``fix deform 1 xy erate R remap x flip yes`` with R = increment / dt
(``tests/data/lammps_xcheck/xcheck_shear.in``) against granjax's
``SimpleShear(increment=..., constant_volume=True)`` run by :func:`granjax.dem.run`.

``--servo``: the height servoed on the mean stress instead, LAMMPS's ``fix deform/pressure 1
xy erate R y pressure/mean p0 ks`` (``fix_modify press`` the virial-only compute), which sets
Ly_{n+1} = Ly_n (1 + dt ks (P_n - p0)) at the end of step n, P_n the virial mean stress of
step n: a plain proportional controller. granjax's servo (:func:`granjax.dem.cell._servo`) is
the same proportional law on the relative error, Ly_{n+1} = Ly_n (1 + r_n), with a first-order
filter r_n = r_{n-1} + s (clip(g (dt / t_c) (P_n / p0 - 1), +-r_max) - r_{n-1}),
s = min(1, dt_ratio / servo_time); with ``servo_time = dt_ratio`` (s = 1: no filter), a cap
r_max that is never reached and g = ks t_c p0 the two are the same controller. (The Scene's
defaults, servo_time = t_c and a cap of 1e-4 per step, make granjax's a filtered one, which
cannot agree step for step.)

The step offset: LAMMPS changes the box at the end of a step (``fix deform`` ``end_of_step``),
granjax before the drift, so LAMMPS's step k computes its forces in the box set at the end of
step k-1. As in the biaxial check, ``change_box`` sets the box of step 1 (tilt t_1 = inc Ly0)
before the run, and the granjax state's initial forces are evaluated in that box (its own
cell stays untilted: step 1 tilts it to t_1). With the servo, granjax's first update would use
the setup's pressure where LAMMPS's box of step 1 is not servoed yet; the state's initial
pressure is set to p0 so that granjax's first servo step is zero, as LAMMPS's.

Compared (every ``--record`` steps and at LAMMPS's dump steps): the stress (LAMMPS ``compute
pressure NULL virial``: Pxx, Pyy, Pxy, compression positive; Pxy = sum (x_i - x_j)_x f_i,y / A
= sum l_x f_y / A is granjax's stress[1, 0], sigma_ab = sum f_a l_b / A, also compression
positive: both codes give the same sign, negative for a positive shear rate), the box
(Ly, tilt), per-disk positions, velocities, spins, forces, torques, and the per-contact forces
of ``compute pair/local`` against the same quantity on granjax's state (the pairs between
owned atoms, as in the biaxial check; the output box is the dump's, after ``fix deform``).
Round-off references: LAMMPS on 1 against 2 MPI ranks (``--mpi``), granjax against granjax
with every position moved by one ulp, and with the cell's origin moved by a quarter cell (the
same physics, every step's drift rounded differently).

Run (about a minute per case on two loaded cores, plus granjax's compile):

    S=experiments/dem_crosscheck_shear.py; A="--lammps LAMMPS_VENV --mpi --work WORKDIR"
    PYTHONPATH=. python $S $A --write-data --friction 0   --increment 1e-5
    PYTHONPATH=. python $S $A --write-data --friction 0.5 --increment 1e-6
    PYTHONPATH=. python $S $A --write-data --friction 0.5 --increment 1e-6 --servo
    PYTHONPATH=. python $S $A --friction 0.5 --increment 1e-5

``--compare-only`` skips LAMMPS and compares granjax with the shipped files of ``--data``
(``tests/test_dem_lammps_shear.py`` does the same).
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import json
import shutil
import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dem_crosscheck as xc  # noqa: E402

from granjax import io, lammps  # noqa: E402
from granjax.dem import Assemblies, Scene, SimpleShear, engine  # noqa: E402
from granjax.dem import lammps as glmp  # noqa: E402
from granjax.dem import run as dem_run  # noqa: E402
from granjax.dem.recorders import Callback  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "lammps_xcheck"
KS = 10.0  # the peer's servo gain, 1 / (time pressure)
STATE_FIELDS = ("position", "velocity", "spin", "force", "torque", "box", "tilt", "flips",
                "history", "normal_force", "tangential_force")


def shear_scene(start: glmp.LammpsState, increment: float, friction: float,
                ks: float = KS) -> Scene:
    """The cross-check's scene: the dump's disks, the peer's dt and skin, the LAMMPS contacts
    (no affine velocity), and a servo that is LAMMPS's proportional one (no filter, no cap,
    gain ks t_c p0)."""
    base = Scene(dt_ratio=0.05, increment=increment, friction=friction,
                 affine_contact_velocity=False, dtype="float64", servo_time=0.05,
                 servo_max_rate=1.0)
    scene = glmp.scene_for(start, base)
    p0 = scene.pressure * scene.normal_stiffness
    return dataclasses.replace(scene, servo_gain=ks * scene.time_unit() * p0)


def run_parameters(scene: Scene, start: glmp.LammpsState, steps: int, servo: bool,
                   ks: float = KS) -> dict:
    """Every number the LAMMPS input needs (17-digit strings on the command line)."""
    lx0, ly0 = float(start.box[0]), float(start.box[1])
    inc, dt = scene.increment, scene.dt()
    v = {"dt": dt, "kn": scene.normal_stiffness,
         "kt": scene.normal_stiffness * scene.stiffness_ratio, "mu": scene.friction,
         "rho": scene.density, "inc": inc, "rate": inc / dt, "lx0": lx0, "ly0": ly0,
         "t1": inc * ly0, "p0": scene.pressure * scene.normal_stiffness, "ks": ks,
         "servo": int(servo), "nsteps": steps}
    for (a, b), (gn, gt) in glmp.matched_damping(scene).items():
        v[f"gn{a}{b}"], v[f"gt{a}{b}"] = gn, gt
    return v


def case_name(friction: float, increment: float, servo: bool) -> str:
    return f"shear_mu{friction:g}_inc{increment:g}" + ("_servo" if servo else "")


def run_lammps_shear(venv: Path, work: Path, start: glmp.LammpsState, params: dict,
                     dump_every: int, ranks: int) -> Path:
    out = work / f"lammps_np{ranks}"
    out.mkdir(parents=True, exist_ok=True)
    lammps.write_state_data_file(out / "start.data", start, density=params["rho"],
                                 title="granjax simple-shear cross-check start")
    shutil.copy(DATA / "xcheck_shear.in", out / "xcheck_shear.in")
    wall = xc.run_lammps(venv, out, ["-in", "xcheck_shear.in", "-var", "data", "start.data",
                                     "-var", "dump_every", str(dump_every),
                                     *xc.lammps_vars(params)], ranks=ranks, log="xcheck.log")
    print(f"LAMMPS simple-shear run, {ranks} rank(s): {wall:.1f} s")
    return out


# -- granjax ------------------------------------------------------------------------------------

_LISTS: dict = {}


def shear_assemblies(scene: Scene, start: glmp.LammpsState, params: dict) -> Assemblies:
    """The one-assembly batch at ``start``: its cell untilted (t0 = 0), its forces evaluated
    in LAMMPS's box of step 1 (tilt t_1, what LAMMPS's run setup uses), springs zero; with
    the servo, its pressure set to p0 (granjax's first servo update zero, as LAMMPS's)."""
    mu = np.array([scene.friction])
    kn = np.array([scene.normal_stiffness])
    ratio = np.array([scene.stiffness_ratio])
    prm = engine.make_params(scene, friction=mu, normal_stiffness=kn, stiffness_ratio=ratio,
                             stage="shear")
    eng = engine.engine_for(scene, "simple_shear")
    box = start.box[None]
    if "start" not in _LISTS:  # one allocation: one compiled chunk for every run
        _LISTS["start"] = engine.init_batch(
            eng, start.position[None], start.velocity[None], start.spin[None], box, prm,
            tilt=np.array([params["t1"]]), tilt_ratio=0.6 * box[0, 0] / box[0, 1]).neighbors
    import jax.numpy as jnp

    from granjax.dem.engine import _tilted_init

    dt = prm.dt.dtype
    st = _tilted_init(eng.simulator)(
        jnp.asarray(start.position[None], dt), jnp.asarray(start.velocity[None], dt),
        jnp.asarray(start.spin[None], dt), jnp.asarray(box, dt), _LISTS["start"], prm,
        jnp.asarray([params["t1"]], dt))
    zero = jnp.zeros(1, dt)
    st = st.set(tilt=zero, tilt0=zero)
    if params["servo"]:
        st = st.set(pressure=jnp.full(1, params["p0"], dt))
    return Assemblies(scene, (-1,), st, mu, kn, ratio, np.array([-1]))


def run_granjax(scene: Scene, start: glmp.LammpsState, params: dict, steps: int, record: int,
                keep_steps=(), perturb: str | None = None):
    """granjax from ``start`` for ``steps`` steps of SimpleShear (constant volume, or the
    servo with ``params["servo"]``): the stress, Ly and tilt every ``record`` steps and the
    host state at ``keep_steps``.

    ``perturb``: "ulp" moves every position by one ulp (once); "shift" moves the origin of
    the cell by a quarter cell in x and y (the same physics: a translation by a quarter of
    each cell vector; but every step's drift rounds differently, the per-step round-off by
    which two codes differ); the kept states are shifted back.

    Returns (steps (R,), stress (R, 2, 2), box (R, 2), tilt (R,), {step: state dict})."""
    start, offset = xc.perturbed(start, perturb)
    asm = shear_assemblies(scene, start, params)
    stage = SimpleShear(strain=steps * scene.increment, increment=scene.increment,
                        constant_volume=not params["servo"])
    keep = {int(k) for k in keep_steps}
    rows, states = [], {}

    def grab(k, state):
        states[k] = {f: np.asarray(getattr(state, f)[0]) for f in STATE_FIELDS}
        states[k]["pairs"] = np.asarray(state.neighbors.idx[0]).T
        pos = states[k]["position"] - offset
        states[k]["position"] = pos - np.floor(pos)

    if 0 in keep:
        grab(0, asm.state)

    def on_chunk(k, state, summary):
        if k % record == 0:
            rows.append((k, summary.stress[0], summary.box[0], summary.tilt[0]))
        if k in keep:
            grab(k, state)

    result = dem_run(stage, asm, [Callback(on_chunk, every_steps=record)],
                     chunk_length=max(record, 100))
    assert result.step == steps, result.step
    return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
            np.array([r[2] for r in rows]), np.array([r[3] for r in rows]), states)


# -- comparison ---------------------------------------------------------------------------------


def load_stress(path: Path) -> dict[int, np.ndarray]:
    """step -> (pxx, pyy, pxy, lx, ly, xy) of the LAMMPS stress file."""
    rows = np.loadtxt(path, ndmin=2)
    return {int(r[0]): r[1:] for r in rows}


def cell_matrix(box, tilt) -> np.ndarray:
    return np.array([[box[0], tilt], [0.0, box[1]]])


def stress_differences(steps, stress, boxes, tilts, rows: dict, p0: float) -> dict:
    """Per recorded step: max |sigma - P| / p0 over xx, yy and xy (LAMMPS Pxy against
    granjax's stress[1, 0]), and the relative differences of Ly and of the tilt."""
    out = {"stress": [], "ly": [], "tilt": []}
    for k, s, b, t in zip(steps, stress, boxes, tilts, strict=True):
        pxx, pyy, pxy, _, ly, xy = rows[int(k)]
        out["stress"].append(max(abs(s[0, 0] - pxx), abs(s[1, 1] - pyy),
                                 abs(s[1, 0] - pxy)) / p0)
        out["ly"].append(abs(b[1] - ly) / ly)
        out["tilt"].append(abs(t - xy) / b[0])
    return {k: np.array(v) for k, v in out.items()}


def read_atoms(path: Path, ids: np.ndarray) -> dict[int, dict]:
    """The per-atom dump's blocks in granjax's order: step -> {x (N, 2) Cartesian, H (2, 2),
    origin, velocity, spin, force, torque}."""
    out = {}
    for step, block in lammps.read_dump(path, "ATOMS").items():
        col = {c: k for k, c in enumerate(block.columns)}
        where = {int(a): k for k, a in enumerate(block.data[:, col["id"]].astype(np.int64))}
        d = block.data[[where[int(a)] for a in ids]]
        h, origin = lammps.cell_from_bounds(block.bounds)
        out[step] = {"x": d[:, [col["x"], col["y"]]], "H": h, "origin": origin,
                     "velocity": d[:, [col["vx"], col["vy"]]], "spin": d[:, col["omegaz"]],
                     "force": d[:, [col["fx"], col["fy"]]], "torque": d[:, col["tqz"]]}
    return out


def particle_differences(mine: dict, ref: dict, scale_force: float) -> dict:
    """Per-disk differences at one step: granjax state dict against a LAMMPS dump block (its
    positions after fix deform's remap into the next cell, so compared in fractional
    coordinates, times granjax's cell)."""
    s_ref = np.linalg.solve(ref["H"], (ref["x"] - ref["origin"]).T).T
    ds = mine["position"] - s_ref
    ds -= np.round(ds)
    h = cell_matrix(mine["box"], mine["tilt"])
    vel = max(float(np.abs(ref["velocity"]).max()), 1e-300)
    return {
        "position_over_d": float(np.abs(ds @ h.T).max()),
        "velocity_rel": float(np.abs(mine["velocity"] - ref["velocity"]).max() / vel),
        "spin_rel": float(np.abs(mine["spin"] - ref["spin"]).max()
                          / max(float(np.abs(ref["spin"]).max()), 1e-300)),
        "force_over_mean_fn": float(np.abs(mine["force"] - ref["force"]).max() / scale_force),
        "torque_over_mean_fn_r": float(np.abs(mine["torque"] - ref["torque"]).max()
                                       / (0.5 * scale_force)),
    }


def pair_local_tilted(position, h_force, h_output, velocity, spin, radius, mass, pairs,
                      history, *, normal_stiffness: float, tangential_stiffness: float,
                      friction: float, damping: dict) -> glmp.PairLocal:
    """:func:`granjax.dem.lammps.pair_local_forces` in tilted cells: what ``compute
    pair/local`` reports, from a granjax state (fractional ``position``), the spring along the
    tangent of the step's geometry (cell ``h_force``), evaluated in the output cell
    ``h_output`` (2, 2) with the end-of-step velocities."""
    i, j = pairs[:, 0], pairs[:, 1]

    def branch(h):
        d = position[j] - position[i]
        d = d - np.round(d)  # the nearest image of a contact when |t| <= Lx / 2
        return d @ np.asarray(h).T

    n_old = branch(h_force)
    n_old = n_old / np.linalg.norm(n_old, axis=1, keepdims=True)
    t_old = np.stack([-n_old[:, 1], n_old[:, 0]], axis=1)
    ell = branch(h_output)
    dist = np.linalg.norm(ell, axis=1)
    keep = dist < radius[i] + radius[j]
    i, j, ell, dist = i[keep], j[keep], ell[keep], dist[keep]
    spring = history[keep, None] * t_old[keep]
    n = ell / dist[:, None]
    kind = io.particle_types(radius, glmp.MAX_SIZE_TYPES)
    gn, gt = np.empty(i.size), np.empty(i.size)
    for (a, b), (g_n, g_t) in damping.items():
        sel = ((kind[i] == a) & (kind[j] == b)) | ((kind[i] == b) & (kind[j] == a))
        gn[sel], gt[sel] = g_n, g_t
    m_eff = mass[i] * mass[j] / (mass[i] + mass[j])
    rel = velocity[j] - velocity[i]
    v_n = np.einsum("ca,ca->c", rel, n)
    rot = radius[i] * spin[i] + radius[j] * spin[j]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    v_t = rel - v_n[:, None] * n - rot[:, None] * t
    fn = np.maximum(normal_stiffness * (radius[i] + radius[j] - dist) - m_eff * gn * v_n, 0.0)
    fs = -(tangential_stiffness * spring + (m_eff * gt)[:, None] * v_t)
    mag = np.linalg.norm(fs, axis=1)
    cap = friction * fn
    scale = np.where(mag > cap, cap / np.where(mag > 0, mag, 1.0), 1.0)
    scale = np.where((mag > cap) & (history[keep] == 0), 0.0, scale)
    return glmp.PairLocal(np.stack([i, j], axis=1), fn[:, None] * n, fs * scale[:, None])


def granjax_pair_local(scene: Scene, state: dict, params: dict, h_output) -> glmp.PairLocal:
    n = scene.n_disks
    pairs = state["pairs"]
    valid = (pairs[:, 0] < n) & (pairs[:, 1] < n)
    radius = scene.radii()
    mass = scene.density * np.pi * radius**2
    return pair_local_tilted(
        state["position"], cell_matrix(state["box"], state["tilt"]), h_output,
        state["velocity"], state["spin"], radius, mass, pairs[valid], state["history"][valid],
        normal_stiffness=params["kn"], tangential_stiffness=params["kt"], friction=params["mu"],
        damping=glmp.matched_damping(scene))


def contact_differences(mine: glmp.PairLocal, theirs: glmp.PairLocal, x: np.ndarray,
                        scale: float) -> dict:
    """Force differences over the contacts between owned atoms (LAMMPS's positions ``x`` (N,
    2) at output: the direct vector is the contact's, shorter than the largest diameter),
    / ``scale`` (the mean normal force)."""

    def inside(pl):
        d = np.linalg.norm(x[pl.pairs[:, 1]] - x[pl.pairs[:, 0]], axis=1)
        keep = d < 2.0
        return {tuple(p): (a, b) for p, a, b in zip(pl.pairs[keep].tolist(), pl.normal[keep],
                                                   pl.shear[keep], strict=True)}

    a, b = inside(mine), inside(theirs)
    common = sorted(a.keys() & b.keys())
    dn = max((np.abs(a[p][0] - b[p][0]).max() for p in common), default=0.0)
    dsh = max((np.abs(a[p][1] - b[p][1]).max() for p in common), default=0.0)
    return {"contacts_granjax": len(a), "contacts_lammps": len(b),
            "only_one": len(a.keys() ^ b.keys()), "compared": len(common),
            "normal_over_mean_fn": float(dn / scale), "shear_over_mean_fn": float(dsh / scale)}


def fmt(x: float) -> str:
    return f"{x:.2e}"


def compare(scene, start, params, lmp_dir: Path, steps: int, record: int, dump_steps,
            mpi_dir: Path | None = None, ext: str = "") -> dict:
    """Runs granjax (and its 1-ulp twin) and compares with the LAMMPS files of ``lmp_dir``."""
    p0 = params["p0"]
    t0 = time.perf_counter()
    keep = sorted({0, *dump_steps})
    ksteps, stress, boxes, tilts, states = run_granjax(scene, start, params, steps, record,
                                                       keep_steps=keep)
    wall = time.perf_counter() - t0
    print(f"granjax: {steps} steps in {wall:.1f} s (compile included)")
    _, stress_u, boxes_u, _, states_u = run_granjax(scene, start, params, steps, record,
                                                    keep_steps=keep, perturb="ulp")
    _, stress_s, _, _, states_s = run_granjax(scene, start, params, steps, record,
                                              keep_steps=keep, perturb="shift")
    rows = load_stress(lmp_dir / f"stress.txt{ext}")
    d = stress_differences(ksteps, stress, boxes, tilts, rows, p0)
    d_ulp = np.array([np.max(np.abs(x - y)) / p0 for x, y in zip(stress, stress_u,
                                                                   strict=True)])
    d_sh = np.array([np.max(np.abs(x - y)) / p0 for x, y in zip(stress, stress_s,
                                                                  strict=True)])
    d_ll = np.full(ksteps.size, np.nan)
    if mpi_dir is not None:
        rows2 = load_stress(mpi_dir / "stress.txt")
        d_ll = np.array([np.max(np.abs(rows[int(k)][:3] - rows2[int(k)][:3])) / p0
                         for k in ksteps])
    s = stress[-1]
    print(f"step {steps}: s11/p0 {s[0, 0] / p0:.6f} s22/p0 {s[1, 1] / p0:.6f} "
          f"s12/p0 {s[0, 1] / p0:.6f} s21/p0 {s[1, 0] / p0:.6f}  LAMMPS Pxy/p0 "
          f"{rows[steps][2] / p0:.6f}  Ly/Ly0 {boxes[-1][1] / params['ly0']:.9f} "
          f"tilt/Lx {tilts[-1] / boxes[-1][0]:.6f}")
    print(f"cell: max relative difference Ly {d['ly'].max():.1e}, tilt / Lx "
          f"{d['tilt'].max():.1e}; Ly(granjax 1 ulp) {np.max(np.abs(boxes - boxes_u)):.1e}")
    print("max |stress difference| / p0: g-L granjax vs LAMMPS (1 rank), L-L2 LAMMPS 1 vs 2 "
          "ranks, g-g+ulp granjax vs granjax with positions moved 1 ulp, g-g+sh with the "
          "cell's origin moved by a quarter cell")
    print("step        g-L      L-L2    g-g+ulp   g-g+sh")
    table = []
    for k, x, y, z, w in zip(ksteps, d["stress"], d_ll, d_ulp, d_sh, strict=True):
        table.append({"step": int(k), "granjax_lammps": float(x), "lammps_np1_np2": float(y),
                      "granjax_ulp": float(z), "granjax_shift": float(w)})
        if k in (10, 50, 100, 200, 500, 1000, 1500, 2000) or k == ksteps[-1]:
            print(f"{int(k):5d}  {fmt(x)}  {fmt(y)}  {fmt(z)}  {fmt(w)}")
    fn0 = states[0]["normal_force"]
    mean_fn = float(np.mean(fn0[fn0 > 0]))
    atoms = read_atoms(lmp_dir / f"atoms.dump{ext}", start.ids)
    atoms2 = read_atoms(mpi_dir / "atoms.dump", start.ids) if mpi_dir is not None else {}
    per_step = []
    for k in dump_steps:
        if k not in atoms or k not in states:
            continue
        ref = atoms[k]
        row = {"step": int(k),
               "granjax_lammps": particle_differences(states[k], ref, mean_fn)}
        u = states_s[k]
        row["granjax_shift"] = particle_differences(states[k], {
            "H": cell_matrix(u["box"], u["tilt"]), "origin": np.zeros(2),
            "x": u["position"] @ cell_matrix(u["box"], u["tilt"]).T, "velocity": u["velocity"],
            "spin": u["spin"], "force": u["force"], "torque": u["torque"]}, mean_fn)
        if k in atoms2:
            row["lammps_np1_np2"] = particle_differences(
                {"position": np.linalg.solve(atoms2[k]["H"], (atoms2[k]["x"]
                                                              - atoms2[k]["origin"]).T).T,
                 "box": np.diag(ref["H"]), "tilt": ref["H"][0, 1], **{
                     f: atoms2[k][f] for f in ("velocity", "spin", "force", "torque")}},
                ref, mean_fn)
        theirs = glmp.read_pair_local(lmp_dir / f"pairs.dump{ext}", start.ids, k,
                                      columns=glmp.PEER_PAIR_COLUMNS)
        mine = granjax_pair_local(scene, states[k], params, ref["H"])
        row["contacts_granjax_lammps"] = contact_differences(mine, theirs, ref["x"], mean_fn)
        h_u = ref["H"].copy()
        row["contacts_granjax_shift"] = contact_differences(
            mine, granjax_pair_local(scene, u, params, h_u), ref["x"], mean_fn)
        per_step.append(row)
    print("per disk and per contact (owned pairs), forces / mean normal force <fn>:")
    print("step  |dx|/d g-L  |dx| g-g+sh  |dF| g-L  |dF| g-g+sh  |dF| L-L2  contacts  "
          "|dfn| g-L  |dfs| g-L  |dfn| g-g+sh  |dfs| g-g+sh")
    for r in per_step:
        g, u, c, cu = (r["granjax_lammps"], r["granjax_shift"], r["contacts_granjax_lammps"],
                       r["contacts_granjax_shift"])
        l2 = r.get("lammps_np1_np2", {}).get("force_over_mean_fn", float("nan"))
        print(f"{r['step']:5d}  {fmt(g['position_over_d'])}  {fmt(u['position_over_d'])}    "
              f"{fmt(g['force_over_mean_fn'])}  {fmt(u['force_over_mean_fn'])}     {fmt(l2)}  "
              f"{c['compared']:4d}/{c['only_one']}  {fmt(c['normal_over_mean_fn'])}  "
              f"{fmt(c['shear_over_mean_fn'])}  {fmt(cu['normal_over_mean_fn'])}     "
              f"{fmt(cu['shear_over_mean_fn'])}")
    return {"steps": steps, "mean_normal_force": mean_fn, "granjax_wall_s": wall,
            "ly_relative_difference": float(d["ly"].max()),
            "tilt_difference_over_lx": float(d["tilt"].max()),
            "final_stress_over_p0": (stress[-1] / p0).tolist(),
            "final_ly_over_ly0": float(boxes[-1][1] / params["ly0"]),
            "stress_vs_step": table, "dumps": per_step}


def _gz(path: Path, text: str) -> None:
    io.atomic_write_bytes(path, gzip.compress(text.encode(), compresslevel=9, mtime=0))


def write_test_data(data: Path, case: str, lmp_dir: Path, params: dict, steps: int,
                    record: int, summary: dict) -> None:
    """The test's files (gzipped text): the stress every ``record`` steps, the per-atom and
    per-contact dumps at the last step, the run's parameters and measured differences."""
    out = data / case
    out.mkdir(parents=True, exist_ok=True)
    rows = [ln for ln in (lmp_dir / "stress.txt").read_text().splitlines()
            if ln.strip() and not ln.startswith("#") and int(ln.split()[0]) % record == 0]
    _gz(out / "stress.txt.gz", "# step pxx pyy pxy lx ly xy (LAMMPS virial stress and box of "
        "the step)\n" + "\n".join(rows) + "\n")
    for name in ("atoms.dump", "pairs.dump"):
        blocks = (lmp_dir / name).read_text().split("ITEM: TIMESTEP")
        last = [b for b in blocks if b.strip() and int(b.split()[0]) == steps]
        _gz(out / f"{name}.gz", "ITEM: TIMESTEP" + last[0])
    info = {"lammps_vars": params, "record": record,
            "lammps_version": "22 Jul 2025 - Update 4 (PyPI lammps[mpi]==2025.7.22.4.0)",
            "input": "xcheck_shear.in",
            "measured": {"stress_vs_step": [r for r in summary["stress_vs_step"]
                                            if r["step"] % 100 == 0],
                         "dumps": [r for r in summary["dumps"] if r["step"] == steps],
                         "ly_relative_difference": summary["ly_relative_difference"],
                         "tilt_difference_over_lx": summary["tilt_difference_over_lx"]}}
    io.atomic_write_json(out / "run.json", info, indent=1)
    print(f"wrote the test data into {out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lammps", type=Path, default=Path("lammps-venv"),
                    help="venv with bin/lmp, bin/mpirun and lib/ (the PyPI lammps[mpi] wheel)")
    ap.add_argument("--work", type=Path, default=Path("runs") / "dem_crosscheck_shear")
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "dem_crosscheck")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--increment", type=float, default=1e-6, help="shear strain per step")
    ap.add_argument("--friction", type=float, default=0.5)
    ap.add_argument("--servo", action="store_true",
                    help="height servoed on p (fix deform/pressure y pressure/mean)")
    ap.add_argument("--dump-every", type=int, default=100)
    ap.add_argument("--record", type=int, default=10)
    ap.add_argument("--mpi", action="store_true", help="also run LAMMPS on 2 MPI ranks")
    ap.add_argument("--write-data", action="store_true", help="write the test's files")
    ap.add_argument("--compare-only", action="store_true",
                    help="no LAMMPS: compare granjax with the files in --data")
    a = ap.parse_args(argv)

    start = glmp.read_state(a.data / "start.dump.gz")
    case = case_name(a.friction, a.increment, a.servo)
    scene = shear_scene(start, a.increment, a.friction)
    mpi_dir, ext = None, ""
    if a.compare_only:
        lmp_dir = a.data / case
        params = json.loads((lmp_dir / "run.json").read_text())["lammps_vars"]
        a.steps, ext = int(params["nsteps"]), ".gz"
        dump_steps = [a.steps]
    else:
        params = run_parameters(scene, start, a.steps, a.servo)
        work = a.work / case
        lmp_dir = run_lammps_shear(a.lammps, work, start, params, a.dump_every, 1)
        if a.mpi:
            mpi_dir = run_lammps_shear(a.lammps, work, start, params, a.dump_every, 2)
        dump_steps = list(range(0, a.steps + 1, a.dump_every))
    summary = compare(scene, start, params, lmp_dir, a.steps, a.record, dump_steps, mpi_dir,
                      ext)
    summary.update({"case": case, "scene": json.loads(scene.to_json()), "lammps_vars": params,
                    "inertial_number": float(scene.inertial_number())})
    if not a.compare_only:
        io.atomic_write_json(a.out / case / "summary.json", summary)
        print(f"wrote {a.out / case / 'summary.json'}")
        if a.write_data:
            write_test_data(a.data, case, lmp_dir, params, a.steps, a.record, summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
