"""granjax against LAMMPS at the critical state in simple shear, on the same packings.

The long-strain companion of ``experiments/dem_crosscheck_shear.py`` (the one-state, 2,000-step
check at round-off; read its docstring for the matched law, servo and cell kinematics). Here
both codes shear the same ``--assemblies`` packings to gamma = ``--strain`` and are compared by
the statistics of the critical-state window, not step by step (the flows are chaotic: they
part after a few thousand steps).

1. **Packings.** :func:`granjax.dem.compact` of the default scene (676 disks, seeds 0..B-1,
   frictionless, to p0 = 2e-4 kn, at rest), as ``experiments/path_independence.py``. Each
   packing is written as a LAMMPS data file (:func:`granjax.lammps.write_state_data_file`:
   17-digit positions, velocities, spins; LAMMPS ids 1..N in granjax's order). The
   tangential springs of the frictionless compaction (the image of the dashpot, vanishing
   at rest) start at zero in LAMMPS; granjax keeps its own.
2. **The law, the same in both.** gran/hooke/history, kn = kt = 1, mu = 0.5, granjax's
   damping ratio 0.37 (tangential 0.5 of it) as one gamma per type pair through ``pair_style
   hybrid`` (:func:`granjax.dem.lammps.matched_damping`), ``limit_damping``, ``fix
   nve/sphere disc``, dt = the Scene's 0.1 t_c. granjax's scene is the default one with
   ``affine_contact_velocity=False`` (LAMMPS's ``remap x``: the contacts see peculiar
   velocities only) and the servo made LAMMPS's proportional controller (``servo_time =
   dt_ratio``: no filter, ``servo_max_rate = 1``: no cap, ``servo_gain = ks t_c p0``, ks =
   10), as the one-state check's ``--servo`` case, where the two agree to round-off.
3. **Simple shear with the height servo.** LAMMPS: ``fix deform/pressure 1 xy erate R y
   pressure/mean p0 ks remap x flip yes`` (R = increment / dt), ``fix_modify press`` the
   virial-only compute; the virial stress and the box every ``--record`` of strain (``fix
   print``), atoms (``id type radius x y``) and contacts (``compute pair/local`` via ``dump
   local``) every ``--snapshot-every``. granjax: :func:`granjax.dem.run` of ``SimpleShear(
   strain, increment)`` (height servo) with ``History(every_strain=record)`` and
   ``Snapshots`` at the same strains.
4. **Compared over the window** (per assembly, then mean +- standard error over assemblies
   and the paired differences granjax - LAMMPS): tau/p = mean |s12| / p (LAMMPS: Pxy =
   sum l_x f_y / A, granjax: the history's s12, the symmetric part; they differ by the
   spins' angular acceleration, zero on average), |q|/p = mean |s11 - s22| / (s11 + s22),
   p, porosity (1 - disk area / cell area of the recorded rows), and from the snapshots, by
   the same granjax topology (:func:`granjax.topology.load_bearing_graph`, pooled per
   assembly as :func:`granjax.analysis.run_statistics`): n-bar of the non-rattlers and the
   rattler fraction; also the geometric census (``contacts="overlap"``), which does not
   depend on how each code reports the contact forces (LAMMPS's ``pair/local`` recomputes
   them at output time, granjax stores the forces of the step).

Other contact laws (``--law hertz``, with ``--tangential-law mindlin`` and ``--rolling-friction``):
LAMMPS's ``pair_style granular hertz/material E e nu tangential linear_history|mindlin ...
[rolling sds k_r 0 mu_r] damping tsuji limit_damping`` (:data:`GRANULAR_PAIR`), granjax's
matched scene as in ``experiments/dem_crosscheck.py`` (zeta_n = alpha(e) / (2 sqrt 1.5), no
tangential or rolling dashpot, the tangential torque's lever arm to the contact point); at one
state these agree to round-off (results/dem_crosscheck/README.md, "Hertz–Mindlin and rolling
resistance").

Usage (results/dem_crosscheck/README.md, "Critical state in simple shear"; about 5 min for 8
assemblies on two loaded cores, LAMMPS serial, one run per assembly, then granjax's batch)::

    PYTHONPATH=. python experiments/dem_critical_shear.py --lammps LAMMPS_VENV \\
        --work WORKDIR --assemblies 8 --increment 4e-6 \\
        --results results/dem_crosscheck/critical_shear/summary.json
    ... --analyse-only   # re-read WORKDIR's dumps and history
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

KS = 10.0  # the peer's servo gain, 1 / (time pressure)

LAMMPS_INPUT = """\
# critical_shear.in -- LAMMPS side of experiments/dem_critical_shear.py: simple shear of a
# granjax packing with the height servoed on the virial mean stress (the law of
# tests/data/lammps_xcheck/xcheck_shear.in, servo 1). Numbers come in as -var strings.
units             lj
dimension         2
atom_style        sphere
boundary          p p p
read_data         ${data}
change_box        all triclinic
set               type 1 density/disc ${rho}
set               type 2 density/disc ${rho}

timestep          ${dt}
comm_modify       vel yes
neighbor          0.2 bin
neigh_modify      delay 0 every 1 check yes

pair_style        hybrid gran/hooke/history ${kn} ${kt} ${gn11} ${gt11} ${mu} 1 limit_damping &
                         gran/hooke/history ${kn} ${kt} ${gn12} ${gt12} ${mu} 1 limit_damping &
                         gran/hooke/history ${kn} ${kt} ${gn22} ${gt22} ${mu} 1 limit_damping
pair_coeff        1 1 gran/hooke/history 1
pair_coeff        1 2 gran/hooke/history 2
pair_coeff        2 2 gran/hooke/history 3

fix               nve all nve/sphere disc
fix               e2d all enforce2d

compute           pvir all pressure NULL virial
variable          pxx equal c_pvir[1]
variable          pyy equal c_pvir[2]
variable          pxy equal c_pvir[4]
fix               stress all print ${record} &
  "$(step) $(v_pxx:%.17g) $(v_pyy:%.17g) $(v_pxy:%.17g) $(lx:%.17g) $(ly:%.17g) $(xy:%.17g)" &
  file stress.txt screen no

fix               cell all deform/pressure 1 xy erate ${rate} y pressure/mean ${p0} ${ks} &
                  remap x flip yes
fix_modify        cell press pvir

compute           pid all property/local patom1 patom2 cutoff radius
compute           pf all pair/local fx fy fz p1 p2 p3 p4 cutoff radius
dump              atoms all custom ${dump_every} atoms.dump id type radius x y
dump_modify       atoms sort id format float %.17g
dump              pairs all local ${dump_every} pairs.dump c_pid[1] c_pid[2] &
                  c_pf[1] c_pf[2] c_pf[4] c_pf[5]
dump_modify       pairs format float %.17g

thermo_style      custom step lx ly xy press
thermo            10000
run               ${nsteps}
"""

#: The pair lines of :data:`LAMMPS_INPUT` for ``pair_style granular`` (``--law hertz``).
GRANULAR_PAIR = """\
pair_style        granular
pair_coeff        * * hertz/material ${modulus} ${restitution} ${nu} tangential ${tangential} &
                  ${kt} 0.0 ${mu} ${extra}
"""


def _parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lammps", type=Path, default=Path("lammps-venv"),
                   help="venv with bin/lmp and lib/ (the PyPI lammps[mpi] wheel)")
    p.add_argument("--work", type=Path, default=Path("runs") / "dem_critical_shear")
    p.add_argument("--results", type=Path,
                   default=ROOT / "results" / "dem_crosscheck" / "critical_shear" / "summary.json")
    p.add_argument("--assemblies", type=int, default=4, help="seeds 0 .. B-1")
    p.add_argument("--increment", type=float, default=4e-6, help="shear strain per step")
    p.add_argument("--strain", type=float, default=0.5)
    p.add_argument("--window", type=float, nargs=2, default=(0.32, 0.5))
    p.add_argument("--record", type=float, default=2e-3, help="strain between stress rows")
    p.add_argument("--snapshot-every", type=float, default=0.02,
                   help="strain between snapshots (both codes; from 0)")
    p.add_argument("--analyse-only", action="store_true")
    p.add_argument("--skip-granjax", action="store_true")
    p.add_argument("--skip-lammps", action="store_true")
    p.add_argument("--law", choices=("linear", "hertz"), default="linear",
                   help="linear: gran/hooke/history; hertz: pair_style granular hertz/material")
    p.add_argument("--modulus", type=float, default=200.0, help="Hertz: E in kn / d_small")
    p.add_argument("--poisson-ratio", type=float, default=0.3)
    p.add_argument("--restitution", type=float, default=0.3, help="Hertz: tsuji's e")
    p.add_argument("--tangential-law", choices=("linear", "mindlin"), default="linear")
    p.add_argument("--rolling-friction", type=float, default=0.0)
    p.add_argument("--rolling-stiffness", type=float, default=1.0, help="k_r / kn")
    return p.parse_args(argv)


def law_scene(args):
    """The default Scene at ``--increment`` with the law of the flags, matched to LAMMPS's
    ``pair_style granular`` (:func:`granjax.dem.lammps.granular_law`)."""
    from granjax.dem import Scene
    from granjax.dem import lammps as glmp

    if args.law == "linear":
        return Scene(increment=args.increment)
    return Scene(increment=args.increment, **glmp.granular_law(
        args.modulus, args.poisson_ratio, args.restitution, args.tangential_law,
        args.rolling_friction, args.rolling_stiffness))


def lammps_input(scene) -> str:
    """:data:`LAMMPS_INPUT`, with :data:`GRANULAR_PAIR` in place of its pair lines for a law
    other than the linear one."""
    if scene.law == "linear":
        return LAMMPS_INPUT
    start = LAMMPS_INPUT.index("pair_style")
    end = LAMMPS_INPUT.index("fix               nve")
    return LAMMPS_INPUT[:start] + GRANULAR_PAIR + "\n" + LAMMPS_INPUT[end:]


def shear_scene(base):
    """``base`` with LAMMPS's contact kinematics (no affine velocity) and servo (proportional,
    no filter, no cap, gain ks t_c p0)."""
    p0 = base.pressure * base.normal_stiffness
    return dataclasses.replace(base, affine_contact_velocity=False, servo_time=base.dt_ratio,
                               servo_max_rate=1.0,
                               servo_gain=KS * base.time_unit() * p0)


def lammps_params(scene, steps: int, record_steps: int, dump_steps: int,
                  restitution: float | None = None) -> dict:
    from granjax.dem import lammps as glmp

    dt = scene.dt()
    v = {"dt": dt, "kn": scene.normal_stiffness,
         "kt": scene.normal_stiffness * scene.stiffness_ratio, "mu": scene.friction,
         "rho": scene.density, "rate": scene.increment / dt,
         "p0": scene.pressure * scene.normal_stiffness, "ks": KS, "nsteps": int(steps),
         "record": int(record_steps), "dump_every": int(dump_steps)}
    for (a, b), (gn, gt) in glmp.matched_damping(scene).items():
        v[f"gn{a}{b}"], v[f"gt{a}{b}"] = gn, gt
    if scene.law == "hertz":
        v.update(glmp.granular_variables(scene, restitution))
    return v


def write_packings(asm, work: Path) -> None:
    """One LAMMPS data file per assembly of the compacted batch."""
    from granjax import lammps

    scene = asm.scene
    radius = scene.radii()
    st = asm.state
    for a in range(len(asm.seeds)):
        box = np.asarray(st.box[a], np.float64)
        state = lammps.LammpsState(
            ids=np.arange(1, radius.size + 1), radius=radius, box=box,
            position=np.asarray(st.position[a], np.float64),
            velocity=np.asarray(st.velocity[a], np.float64),
            spin=np.asarray(st.spin[a], np.float64),
            force=np.full((radius.size, 2), np.nan), torque=np.full(radius.size, np.nan),
            timestep=0)
        folder = work / "lammps" / f"a{a}"
        folder.mkdir(parents=True, exist_ok=True)
        lammps.write_state_data_file(folder / "start.data", state, density=scene.density,
                                     title=f"granjax compacted packing, seed {asm.seeds[a]}")


def run_lammps_all(venv: Path, work: Path, b: int, params: dict,
                   text: str = LAMMPS_INPUT) -> list[dict]:
    from granjax import lammps

    out = []
    for a in range(b):
        folder = work / "lammps" / f"a{a}"
        (folder / "critical_shear.in").write_text(text)
        run = lammps.run_lammps(["-in", "critical_shear.in", "-var", "data", "start.data"],
                                lmp=venv / "bin" / "lmp", cwd=folder, log="lammps.log",
                                variables=params)
        loop = run.loop_times()[-1]
        rec = {"assembly": a, "wall_s": run.wall_s, "loop_s": loop,
               "particle_steps_per_s": params["nsteps"] * N_DISKS[0] / loop,
               "load_average_end": os.getloadavg()[0]}
        print(f"LAMMPS assembly {a}: wall {run.wall_s:.1f} s, loop {loop:.1f} s, "
              f"{rec['particle_steps_per_s']:.3g} particle-steps/s, load "
              f"{rec['load_average_end']:.2f}", flush=True)
        out.append(rec)
    return out


N_DISKS = [676]


# -- analysis ------------------------------------------------------------------------------------


def graph_counts(snap) -> dict:
    """n-bar of the non-rattlers and the rattler fraction of one snapshot, force census and
    geometric (overlap) census, as (coordination counts, rattlers, disks) for pooling."""
    from granjax import topology

    s = topology.read_snapshot(snap)
    out = {}
    for name, kw in (("force", {}), ("overlap", {"contacts": "overlap"})):
        g = topology.load_bearing_graph(s, **kw)
        out[name] = topology.graph_statistics(g, topology.faces(g))
    return out


def pooled(stats: list[dict]) -> dict:
    from granjax import topology

    res = {}
    for name in ("force", "overlap"):
        p = topology.pool_statistics([s[name] for s in stats])
        res[name] = (float(p.mean_coordination), float(p.rattler_fraction))
    return res


def window_stress(strain, s11, s22, s12, porosity, window) -> dict:
    win = (strain >= window[0] - 1e-9) & (strain <= window[1] + 1e-9)
    s11, s22, s12, por = s11[win], s22[win], s12[win], porosity[win]
    p = 0.5 * (s11 + s22)
    return {"tau_over_p": float(np.mean(np.abs(s12) / p)),
            "q_over_p": float(np.mean(np.abs(s11 - s22) / (s11 + s22))),
            "p": float(np.mean(p)), "porosity": float(np.mean(por)), "rows": int(win.sum())}


def analyse_granjax(folder: Path, b: int, window) -> list[dict]:
    from granjax import analysis, runs

    h = runs.read_history(folder / runs.HISTORY)
    col = {c: k for k, c in enumerate(runs.HISTORY_COLUMNS)}
    per = []
    snaps = analysis.snapshot_files(folder, tuple(window))
    for a in range(b):
        sel = h[:, col["assembly"]] == a
        row = window_stress(h[sel, col["strain"]], h[sel, col["s11"]], h[sel, col["s22"]],
                            h[sel, col["s12"]], h[sel, col["porosity"]], window)
        stats = [graph_counts(path) for aa, _s, path in snaps if aa == a]
        pool = pooled(stats)
        row.update(snapshots=len(stats), mean_coordination=pool["force"][0],
                   rattler_fraction=pool["force"][1], mean_coordination_overlap=pool["overlap"][0],
                   rattler_fraction_overlap=pool["overlap"][1])
        per.append(row)
    return per


def analyse_lammps(work: Path, b: int, window, increment: float, disk_area: float) -> list[dict]:
    from granjax import lammps

    per = []
    for a in range(b):
        folder = work / "lammps" / f"a{a}"
        rows = np.loadtxt(folder / "stress.txt", ndmin=2)
        strain = rows[:, 0] * increment
        por = 1.0 - disk_area / (rows[:, 4] * rows[:, 5])
        row = window_stress(strain, rows[:, 1], rows[:, 2], rows[:, 3], por, window)
        snaps = lammps.from_lammps(folder / "atoms.dump", folder / "pairs.dump",
                                   columns=lammps.PEER_PAIR_COLUMNS, order="id")
        stats = [graph_counts(s) for s in snaps
                 if window[0] - 1e-9 <= s["meta"]["timestep"] * increment <= window[1] + 1e-9]
        pool = pooled(stats)
        row.update(snapshots=len(stats), mean_coordination=pool["force"][0],
                   rattler_fraction=pool["force"][1], mean_coordination_overlap=pool["overlap"][0],
                   rattler_fraction_overlap=pool["overlap"][1])
        per.append(row)
    return per


KEYS = ("tau_over_p", "mean_coordination", "rattler_fraction", "porosity", "q_over_p", "p",
        "mean_coordination_overlap", "rattler_fraction_overlap")


def main(argv=None) -> int:
    args = _parse(argv)
    from granjax.cli import use_host_devices

    use_host_devices()
    import jax

    jax.config.update("jax_enable_x64", True)
    from granjax import dem, io
    from granjax.analysis import mean_sem
    from granjax.dem import SimpleShear, recorders

    b, inc = args.assemblies, args.increment
    base = law_scene(args)
    scene = shear_scene(base)
    N_DISKS[0] = scene.n_disks
    steps = int(round(args.strain / inc))
    record_steps = int(round(args.record / inc))
    dump_steps = int(round(args.snapshot_every / inc))
    snaps = [k * args.snapshot_every for k in range(int(round(args.strain
                                                               / args.snapshot_every)) + 1)]
    disk_area = float(np.sum(np.pi * scene.radii() ** 2))
    walls_path = args.work / "walls.json"
    walls = json.loads(walls_path.read_text()) if walls_path.exists() else {}
    params = lammps_params(scene, steps, record_steps, dump_steps,
                           args.restitution if scene.law == "hertz" else None)
    print(f"{b} assemblies x {scene.n_disks} disks x {steps} steps = "
          f"{b * scene.n_disks * steps:.3g} particle-steps per code; granjax I "
          f"{scene.inertial_number():.3g}", flush=True)
    if not args.analyse_only:
        args.work.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        asm = dem.compact(base, list(range(b)), progress=False)
        walls["compaction_s"] = time.perf_counter() - t0
        print(f"compaction: {walls['compaction_s']:.1f} s", flush=True)
        write_packings(asm, args.work)
        if not args.skip_lammps:
            walls["lammps"] = run_lammps_all(args.lammps, args.work, b, params,
                                             lammps_input(scene))
        if not args.skip_granjax:
            asm = dataclasses.replace(asm, scene=scene)
            recs = [recorders.History(every_strain=args.record), recorders.Snapshots(snaps),
                    recorders.Progress(False)]
            t0 = time.perf_counter()
            res = dem.run(SimpleShear(strain=args.strain, increment=inc), asm, recs,
                          out=args.work / "granjax")
            w = time.perf_counter() - t0
            done = int(np.max(res.run.final_steps))
            walls["granjax"] = {"wall_s": w, "steps": done, "assemblies": b,
                                "particle_steps_per_s": b * scene.n_disks * done / w,
                                "load_average_end": os.getloadavg()[0]}
            print(f"granjax: {w:.1f} s (compile included), {done} steps, "
                  f"{walls['granjax']['particle_steps_per_s']:.3g} particle-steps/s, load "
                  f"{os.getloadavg()[0]:.2f}", flush=True)
        walls_path.write_text(json.dumps(walls, indent=1) + "\n")
    g = analyse_granjax(args.work / "granjax", b, args.window)
    lm = analyse_lammps(args.work, b, args.window, inc, disk_area)
    doc = {"assemblies": b, "seeds": list(range(b)), "disks": scene.n_disks, "increment": inc,
           "strain": args.strain, "window": list(args.window), "steps": steps,
           "record_strain": args.record, "snapshot_every_strain": args.snapshot_every,
           "granjax_inertial_number": float(scene.inertial_number()),
           "scene": json.loads(scene.to_json()), "lammps_vars": params,
           "lammps_version": "22 Jul 2025 - Update 4 (PyPI lammps[mpi]==2025.7.22.4.0)",
           "walls": walls, "granjax": {}, "lammps": {}, "granjax_minus_lammps": {}}
    for k in KEYS:
        x, y = np.array([r[k] for r in g]), np.array([r[k] for r in lm])
        doc["granjax"][k] = list(mean_sem(x))
        doc["lammps"][k] = list(mean_sem(y))
        doc["granjax_minus_lammps"][k] = list(mean_sem(x - y))
    doc["per_assembly"] = {"granjax": g, "lammps": lm}
    args.results.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.results, doc, indent=1)
    print(f"{'':28s} {'granjax':>20s} {'LAMMPS':>20s} {'granjax - LAMMPS':>20s}")
    for k in KEYS:
        gx, ly, d = doc["granjax"][k], doc["lammps"][k], doc["granjax_minus_lammps"][k]
        print(f"{k:28s} {gx[0]:10.5g} ± {gx[1]:<8.2g} {ly[0]:10.5g} ± {ly[1]:<8.2g} "
              f"{d[0]:+10.4g} ± {d[1]:<8.2g}  ({abs(d[0]) / d[1]:.1f} s.e.)")
    print(f"wrote {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
