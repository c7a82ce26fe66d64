"""The rattler gap, decided by experiment: paired protocol variants at one inertial number.

Our critical-state rattler fraction stays near 14.5 % below I = 5e-4 against the paper's
≈ 11 %, with n̄ near the paper's 3.23. Each variant here changes one protocol detail the
paper leaves open, on the baseline's packings (the same seeds, compacted once), at the
baseline's inertial number, and each row is the paired difference variant − baseline per
assembly, then mean ± standard error over the assemblies (:func:`granjax.analysis.mean_sem`),
for the rattler fraction, n̄, the porosity and q/p (:func:`granjax.analysis.run_statistics`
over the critical-state window, as the reports):

- ``shear_drag=<γ>``: a global, mass-proportional drag in the shear stage
  (``Scene.shear_drag``, γ per t_c, on the peculiar velocities and the spins; Cundall &
  Strack's global damping), at three levels;
- ``tangential_damping=0`` and ``=1`` (the tangential dashpot off, and equal to the normal
  one; the baseline's is half): one batch with the baseline (per-assembly values);
- ``servo_gain x0.25`` and ``x4`` (``Scene.servo_gain``);
- ``settled``: the baseline's window snapshots relaxed at zero strain rate (the width held,
  the height servoed on p, ``--settle-steps`` steps from the full state, springs included)
  before counting; its q/p and porosity are those of the relaxed states against the same
  states before relaxing;
- ``census gap 0.001 d``: the baseline's window snapshots recounted with the pairs within a
  gap of 1e-3 mean diameters counted as contacts (n̄, rattlers and P_n recounted; the
  porosity and q/p are the baseline's, Δ = 0);
- ``indentation=whole`` / ``indentation=share``: the compaction target read as the paper's
  "mean contact indentation 2e-4 of the mean radius", the whole overlap or each disk's share
  of it (half the overlap: 4e-4 R of overlap) (:func:`granjax.dem.pressure_for_indentation`);
  a target met by the baseline's own pressure within the tolerance is the baseline itself
  (Δ = 0 by construction); another pressure is sheared at the increment that keeps the
  baseline's I (I ∝ increment / sqrt(p)).

Writes ``OUT/<variant>/`` run folders, ``OUT/packings.npz`` (the compacted baseline
packings) and ``OUT/summary.json`` ({"format_version", "inertial_number", "increment",
"dt_ratio", "assemblies", "baseline": {stat, stat_sem}, "variants": [{"variant",
"inertial_number", "d_<stat>", "d_<stat>_sem", "verdicts": {stat: verdict record}}]}); a
finished variant is not rerun. ``--only`` runs some of them (two processes may share
``OUT``, one variant each at a time)::

    python experiments/rattler_variants.py OUT [--assemblies 8] [--increment 4e-6]
        [--dt-ratio 0.2] [--settle-steps 20000] [--only NAME ...] [--summarize]
    python experiments/rattler_variants.py --reproject --results DIR   # onto a new lowest I
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

STATS = ("rattler_fraction", "mean_coordination", "porosity", "q_over_p")
DRAG_LEVELS = (1e-3, 1e-2, 1e-1)
#: name -> Scene fields (the shear-stage variants run as their own batch).
SCENE_VARIANTS = {**{f"shear_drag={g:g}": {"shear_drag": g} for g in DRAG_LEVELS},
                  "servo_gain x0.25": {"servo_gain": 0.25}, "servo_gain x4": {"servo_gain": 4.0}}
#: the variants of the one batch with the baseline: per-assembly tangential damping.
BATCH_VARIANTS = {"baseline": 0.5, "tangential_damping=0": 0.0, "tangential_damping=1": 1.0}
INDENTATION = {"indentation=whole": 2e-4, "indentation=share": 4e-4}
NAMES = (tuple(BATCH_VARIANTS) + tuple(SCENE_VARIANTS) + ("settled", "census gap 0.001 d")
         + tuple(INDENTATION))
BATCH = "batch"  # the folder of the baseline's batch
DONE = "variant_done.json"
GAP = 1e-3
SETTLE_INCREMENT = 1e-12  # "zero" strain rate: the width held (total strain steps x 1e-12)


def _base(args):
    from granjax.dem.scene import Scene

    return Scene(increment=args.increment, dt_ratio=args.dt_ratio)


def packings(out: Path, base, seeds):
    """The baseline's compacted packings (compacted once, kept in ``OUT/packings.npz``)."""
    import jax

    from granjax.dem import compact

    path = out / "packings.npz"
    if not path.exists():
        packed = compact(base, seeds, friction=[base.friction] * len(seeds), progress=False)
        st = jax.device_get(packed.state)
        np.savez(path.with_suffix(".tmp.npz"), position=st.position, velocity=st.velocity,
                 spin=st.spin, box=st.box, steps=packed.compaction_steps,
                 indentation=[d["mean_indentation_over_mean_radius"] for d in packed.summary()])
        path.with_suffix(".tmp.npz").replace(path)
    return dict(np.load(path))


def assemble(base, pk, seeds, repeat=1, **values):
    from granjax.dem.assemblies import assemble as _assemble

    tile = (lambda x: np.concatenate([x] * repeat))  # noqa: E731
    return _assemble(base, tile(pk["position"]), tile(pk["box"]), seeds=list(seeds) * repeat,
                     velocity=tile(pk["velocity"]), spin=tile(pk["spin"]),
                     compaction_steps=tile(pk["steps"]), **values)


class Capture:
    """A recorder keeping host copies of the whole state at the window snapshots' steps."""

    def __init__(self, strains):
        self.strains, self.taken = tuple(strains), {}

    def events(self, run):
        return sorted({int(run.stage.step_of(s, run.increments)[0]) for s in self.strains})

    def open(self, run, state, summary):
        self._steps = {int(run.stage.step_of(s, run.increments)[0]): s for s in self.strains}

    def chunk(self, run, k, state, summary):
        import jax

        if k in self._steps:
            self.taken[self._steps[k]] = jax.device_get(state)

    def close(self, run, k, state):
        return None


def run_batch(out: Path, base, pk, seeds, args):
    """The baseline and the tangential-damping variants in one batch; then the settled
    recount of the baseline's window snapshots."""
    import jax

    from granjax import io
    from granjax.dem import Biaxial, shear

    folder = out / BATCH
    b = len(seeds)
    if not (folder / DONE).exists():
        folder.mkdir(parents=True, exist_ok=True)
        zt = np.repeat(list(BATCH_VARIANTS.values()), b)
        asm = assemble(base, pk, seeds, repeat=len(BATCH_VARIANTS), tangential_damping=zt)
        window = [s for s in base.snapshot_strains if s > 0]
        cap = Capture(window)
        res = shear(base, asm, out=folder, progress=not args.quiet, recorders_extra=[cap])
        for s, st in cap.taken.items():  # the baseline's rows, relaxed at zero strain rate
            sub = dataclasses.replace(res.assemblies, state=jax.tree_util.tree_map(
                jax.numpy.asarray, st)).select(range(b))
            steps = args.settle_steps
            where = out / "settled" / f"strain{s:.5f}"
            r = shear(base, sub, out=where, progress=False,
                      stage=Biaxial(strain=steps * SETTLE_INCREMENT, increment=SETTLE_INCREMENT),
                      snapshots=(steps * SETTLE_INCREMENT,),
                      record_strain=steps * SETTLE_INCREMENT)
            (where / "relaxed").mkdir(exist_ok=True)
            for (a, label), snap in r.snapshots.items():  # the end state (label > 0)
                if label > 0:
                    io.write_snapshot(where / "relaxed" / f"a{a:03d}.npz", **snap)
        io.atomic_write_json(folder / DONE, {"variants": list(BATCH_VARIANTS),
                                             "assemblies_per_variant": b,
                                             "settle_steps": args.settle_steps})
    return folder


def run_scene_variant(out: Path, name: str, base, pk, seeds, args):
    from granjax import io
    from granjax.dem import shear

    folder = out / name
    if (folder / DONE).exists():
        return folder
    fields = dict(SCENE_VARIANTS[name])
    if "servo_gain" in fields:
        fields["servo_gain"] = base.servo_gain * fields["servo_gain"]
    scene = dataclasses.replace(base, **fields)
    folder.mkdir(parents=True, exist_ok=True)
    shear(scene, assemble(scene, pk, seeds), out=folder, progress=not args.quiet)
    io.atomic_write_json(folder / DONE, {"variant": name, "scene": json.loads(scene.to_json())})
    return folder


def run_indentation(out: Path, name: str, base, pk, seeds, args):
    from granjax import io
    from granjax.dem import pressure_for_indentation, shear

    folder = out / name
    if (folder / DONE).exists():
        return folder
    target = INDENTATION[name]
    measured = float(np.mean(pk["indentation"]))
    folder.mkdir(parents=True, exist_ok=True)
    rec = {"variant": name, "target": target, "baseline_indentation": measured}
    if abs(measured / target - 1) <= 0.02:  # pressure_for_indentation's first compaction
        rec.update(same_as_baseline=True, pressure=base.pressure)
    else:
        scene, packed = pressure_for_indentation(base, seeds, target, progress=False,
                                                 friction=[base.friction] * len(seeds))
        # the baseline's I at this pressure: I = (increment / dt) d sqrt(rho / p)
        scene = dataclasses.replace(
            scene, increment=base.increment * float(np.sqrt(scene.pressure / base.pressure)))
        rec.update(same_as_baseline=False, pressure=scene.pressure, increment=scene.increment,
                   indentation=float(np.mean([d["mean_indentation_over_mean_radius"]
                                              for d in packed.summary()])))
        shear(scene, packed, out=folder, progress=not args.quiet)
    io.atomic_write_json(folder / DONE, rec)
    return folder


# -- the statistics ------------------------------------------------------------------------------

def _per_assembly(st, rows):
    return {k: np.asarray(getattr(st, k))[rows] for k in STATS}


def _settled(out: Path, base_rows: dict, b: int):
    """Per assembly: the settled snapshots' n̄ and rattlers (pooled as run_statistics) and
    the mean over the snapshots of the change of q/p and porosity on relaxing."""
    from granjax import runs, topology

    stats = [[] for _ in range(b)]
    dq, dp = [], []
    for folder in sorted((out / "settled").glob("strain*")):
        hist = runs.read_history(folder / runs.HISTORY)
        col = {c: runs.column(c, runs.HISTORY_COLUMNS) for c in ("assembly", "q_over_p",
                                                               "porosity")}
        first, last = [], []
        for a in range(b):  # the rows before and after relaxing, in the order written
            r = hist[hist[:, col["assembly"]] == a]
            first.append(r[0])
            last.append(r[-1])
        first, last = np.array(first), np.array(last)
        dq.append(last[:, col["q_over_p"]] - first[:, col["q_over_p"]])
        dp.append(last[:, col["porosity"]] - first[:, col["porosity"]])
        for path in sorted((folder / "relaxed").glob("a*.npz")):
            a = int(path.stem[1:])
            g = topology.load_bearing_graph(topology.read_snapshot(path))
            stats[a].append(topology.graph_statistics(g, topology.faces(g)))
    pooled = [topology.pool_statistics(s) for s in stats]
    d = {"mean_coordination": np.array([p.mean_coordination for p in pooled])
         - base_rows["mean_coordination"],
         "rattler_fraction": np.array([p.rattler_fraction for p in pooled])
         - base_rows["rattler_fraction"],
         "q_over_p": np.mean(dq, axis=0), "porosity": np.mean(dp, axis=0)}
    return d, len(dq)


def _census(batch: Path, b: int, base_rows: dict):
    """Per assembly: n̄, rattlers and P_n of the baseline's window snapshots with the pairs
    within GAP mean diameters counted as contacts (pooled over each assembly's snapshots)."""
    from granjax import analysis, topology

    m, n, rat, tot = (np.zeros((2, b)) for _ in range(4))
    counts = np.zeros((2, b, 16), np.int64)
    for a, _s, path in analysis.snapshot_files(batch):
        if a >= b:
            continue
        snap = topology.read_snapshot(path)
        gap = GAP * float(2 * np.mean(snap.radii))
        for k, g in enumerate((topology.load_bearing_graph(snap), topology.load_bearing_graph(
                topology.with_near_pairs(snap, gap), contacts="overlap", gap=gap))):
            c = np.asarray(g.coordination)
            c = c[c > 0]
            m[k, a] += c.sum()
            n[k, a] += c.size
            rat[k, a] += g.rattler_fraction * snap.radii.size
            tot[k, a] += snap.radii.size
            counts[k, a] += np.bincount(c, minlength=16)[:16]
    nbar, ratt = m / n, rat / tot
    # this recount's default census must be run_statistics' (the check of the recount)
    check = {"mean_coordination": float(np.max(np.abs(nbar[0] - base_rows["mean_coordination"]))),
             "rattler_fraction": float(np.max(np.abs(ratt[0] - base_rows["rattler_fraction"])))}
    d = {"mean_coordination": nbar[1] - nbar[0], "rattler_fraction": ratt[1] - ratt[0],
         "q_over_p": np.zeros(b), "porosity": np.zeros(b)}
    return d, counts[1], check


def summarize(out: Path, args, b: int) -> dict:
    from granjax import io, paper
    from granjax.analysis import mean_sem, run_statistics
    from granjax.reproduce._verdicts import verdict

    batch = run_statistics(out / BATCH)
    ids = np.asarray(batch.assemblies)
    rows = {name: np.nonzero((ids >= k * b) & (ids < (k + 1) * b))[0]
            for k, name in enumerate(BATCH_VARIANTS)}
    base_rows = _per_assembly(batch, rows["baseline"])
    inertial = float(np.mean(np.asarray(batch.inertial_number)[rows["baseline"]]))
    doc = {"inertial_number": inertial, "increment": args.increment,
           "dt_ratio": args.dt_ratio, "assemblies": b, "settle_steps": args.settle_steps,
           "census_gap": GAP, "drag_levels_per_t_c": list(DRAG_LEVELS),
           "paper": {"rattler_fraction": paper.RATTLER_FRACTION,
                     "mean_coordination": paper.MEAN_COORDINATION},
           "baseline": {}, "variants": []}
    for k in STATS:
        doc["baseline"][k], doc["baseline"][k + "_sem"] = mean_sem(base_rows[k])
    pn = batch.coordination_distribution(rows["baseline"])
    doc["baseline"]["coordination_distribution"] = pn.tolist()

    def add(name, d, i_num, **extra):
        rec = {"variant": name, "inertial_number": i_num, **extra, "verdicts": {}}
        for k in STATS:
            m, s = mean_sem(d[k])
            rec["d_" + k], rec["d_" + k + "_sem"] = m, s
            v = verdict(f"rattler_variants.{name}.d_{k}", m, s if s > 0 else None, 0.0)
            rec["verdicts"][k] = v
        # the variant's own n̄ and rattlers against the paper's (paired shift + baseline)
        for k in ("rattler_fraction", "mean_coordination"):
            val = base_rows[k] + d[k]
            m, s = mean_sem(val)
            rec[k], rec[k + "_sem"] = m, s
            rec["verdicts"]["paper_" + k] = verdict(f"rattler_variants.{name}.{k}", m, s,
                                                    doc["paper"][k])
        doc["variants"].append(rec)

    for name in list(BATCH_VARIANTS)[1:]:
        r = _per_assembly(batch, rows[name])
        add(name, {k: r[k] - base_rows[k] for k in STATS},
            float(np.mean(np.asarray(batch.inertial_number)[rows[name]])))
    add("baseline", {k: np.zeros(b) for k in STATS}, inertial)
    doc["variants"].insert(0, doc["variants"].pop())
    for name in list(SCENE_VARIANTS) + list(INDENTATION):
        folder = out / name
        if not (folder / DONE).exists():
            continue
        info = json.loads((folder / DONE).read_text())
        if info.get("same_as_baseline"):
            add(name, {k: np.zeros(b) for k in STATS}, inertial, same_as_baseline=True,
                note=f"the baseline's mean indentation {info['baseline_indentation']:.3g} R "
                     f"meets the target {info['target']:g} R within 2 %: the baseline itself")
            continue
        st = run_statistics(folder)
        if not np.array_equal(np.asarray(st.assemblies), np.arange(b)):
            raise ValueError(f"{folder}: not the baseline's assemblies")
        r = _per_assembly(st, np.arange(b))
        extra = {k: info[k] for k in ("pressure", "increment", "indentation") if k in info}
        add(name, {k: r[k] - base_rows[k] for k in STATS},
            float(np.mean(st.inertial_number)), **extra)
    if (out / "settled").exists():
        d, n = _settled(out, base_rows, b)
        add("settled", d, inertial, snapshots_per_assembly=n, settle_steps=args.settle_steps)
    d, counts, check = _census(out / BATCH, b, base_rows)
    add("census gap 0.001 d", d, inertial,
        coordination_distribution=(counts.sum(0) / counts.sum()).tolist(),
        default_census_check_max_abs=check)
    io.atomic_write_json(out / "summary.json", doc, indent=1)
    return doc


# -- the written results -------------------------------------------------------------------------

LABELS = {"rattler_fraction": "Δ rattlers (points)", "mean_coordination": "Δ n̄",
          "porosity": "Δ porosity", "q_over_p": "Δ q/p"}


def lowest_run(root: Path) -> dict | None:
    """The paper-scale reproduction's lowest-I run (rattlers, n̄ and their s.e.) from
    ``results/reproduce/analysis.json``'s I series (None if absent)."""
    path = root / "results" / "reproduce" / "analysis.json"
    if not path.exists():
        return None
    lim = json.loads(path.read_text())["limit"]
    k = int(np.argmin(lim["inertial_number"]))
    out = {"source": "results/reproduce/analysis.json", "run": lim["runs"][k],
           "inertial_number": lim["inertial_number"][k]}
    for stat in ("rattler_fraction", "mean_coordination"):
        out[stat], out[stat + "_sem"] = lim[stat]["mean"][k], lim[stat]["sem"][k]
    census = root / "results" / "reproduce" / "rattler_variants.json"
    if census.exists():  # the near-contact census's shift measured on that run's graphs
        c = json.loads(census.read_text())
        v = next((v for v in c["variants"] if v["variant"].endswith(f"gap of {GAP:g} d")), None)
        if v and c.get("run") == out["run"]:
            out["census"] = {"source": "results/reproduce/rattler_variants.json",
                             "d_rattler_fraction": v["d_rattler_fraction"],
                             "d_rattler_fraction_sem": v["d_rattler_fraction_sem"]}
    return out


def project(doc: dict, low: dict) -> None:
    """Each variant's paired shift carried to the lowest-I run (its value + Δ, s.e. in
    quadrature), with the verdicts against the paper's rattlers and n̄ (added in place)."""
    from granjax.reproduce._verdicts import verdict

    doc["lowest_inertial"] = low
    cen = low.pop("census", None)
    if cen:
        doc["census_lowest_inertial"] = cen
    for rec in doc["variants"]:
        rec["projected"] = {}
        for stat in ("rattler_fraction", "mean_coordination"):
            v = low[stat] + rec["d_" + stat]
            se = float(np.hypot(low[stat + "_sem"], rec["d_" + stat + "_sem"]))
            rec["projected"][stat], rec["projected"][stat + "_sem"] = v, se
            rec["verdicts"]["projected_" + stat] = verdict(
                f"rattler_variants.{rec['variant']}.projected_{stat}", v, se,
                doc["paper"][stat])
        r, n = (rec["verdicts"]["projected_" + k]["words"]
                for k in ("rattler_fraction", "mean_coordination"))
        rec["closes_gap"] = r in ("consistent with", "below") and n == "consistent with"


def _pm(m, s, k=1.0, d=3):
    if m is None or not np.isfinite(m):
        return "—"
    if s is None or not np.isfinite(s) or s == 0:
        return f"{k * m:+.{d}f} (≡ 0)" if m == 0 else f"{k * m:+.{d}f}"
    return f"{k * m:+.{d}f} ± {k * s:.{d}f}"


def _words(v) -> str:
    from granjax.reproduce._verdicts import ztext

    if v["words"] in ("no standard error", "no value"):
        return "≡ 0" if v["value"] == 0 else v["words"]
    return f"{v['words']} ({ztext(v)})"


def section(doc: dict) -> str:
    """The table and the verdict sentences (the reports' section, README's body)."""
    b = doc["baseline"]
    lines = [
        f"Paired variants at one inertial number, I = {doc['inertial_number']:.2g} (increment "
        f"{doc['increment']:g}, dt {doc['dt_ratio']:g} t_c, {doc['assemblies']} assemblies "
        "on the baseline's seeds; statistics over the window 0.16–0.25 as the reports). Each "
        "Δ is variant − baseline per assembly, then mean ± s.e. over the assemblies; each "
        "verdict is the reports' rule (above / below only at |z| ≥ 2, otherwise consistent "
        "with). Baseline at this I: rattlers "
        f"{100 * b['rattler_fraction']:.2f} ± {100 * b['rattler_fraction_sem']:.2f} %, n̄ "
        f"{b['mean_coordination']:.3f} ± {b['mean_coordination_sem']:.3f}, porosity "
        f"{b['porosity']:.4f} ± {b['porosity_sem']:.4f}, q/p {b['q_over_p']:.3f} ± "
        f"{b['q_over_p_sem']:.3f}.", "",
        "| variant | I | " + " | ".join(LABELS.values()) + " | rattlers, n̄ at this I | "
        "rattlers, n̄ at the lowest I, projected |",
        "|---|---|" + "---|" * (len(LABELS) + 2)]
    for rec in doc["variants"]:
        if rec["variant"] == "baseline":
            continue
        cells = [_pm(rec["d_" + k], rec["d_" + k + "_sem"], 100.0 if k == "rattler_fraction"
                     else 1.0, 2 if k == "rattler_fraction" else 3 if k != "porosity" else 4)
                 for k in LABELS]
        pr = rec.get("projected") or {}
        own = (f"{100 * rec['rattler_fraction']:.1f} ± {100 * rec['rattler_fraction_sem']:.1f} %,"
               f" {rec['mean_coordination']:.3f} ± {rec['mean_coordination_sem']:.3f}")
        proj = ([f"{100 * pr['rattler_fraction']:.1f} ± {100 * pr['rattler_fraction_sem']:.1f} %,"
                 f" {pr['mean_coordination']:.3f} ± {pr['mean_coordination_sem']:.3f}"]
                if pr else ["—"])
        proj = [own] + proj
        lines.append(f"| {rec['variant']} | {rec['inertial_number']:.2g} | "
                     + " | ".join(cells) + " | " + " | ".join(proj) + " |")
    low = doc.get("lowest_inertial")
    lines += ["", "Verdicts (Δ against 0, by the reports' rule):", ""]
    for rec in doc["variants"]:
        if rec["variant"] == "baseline":
            continue
        v = rec["verdicts"]
        parts = [f"{LABELS[k].replace(' (points)', '')} {_words(v[k])}" for k in LABELS]
        lines.append(f"- **{rec['variant']}**: " + "; ".join(parts) + ".")
    var = [r for r in doc["variants"] if r["variant"] != "baseline"]
    lower = [r for r in var if r["verdicts"]["rattler_fraction"]["words"] == "below"]
    other = [r["variant"] for r in var if r not in lower]
    lines += ["", "Rattlers not lowered (Δ consistent with 0, or above it: away from the "
              "paper): " + (", ".join(other) or "none") + ". Rattlers lowered: "
              + ("; ".join(f"{r['variant']} ({100 * r['d_rattler_fraction']:+.1f} points, with "
                           f"Δ n̄ {r['d_mean_coordination']:+.3f}: "
                           f"{r['verdicts']['mean_coordination']['words']} 0; at this I "
                           f"rattlers {_words(r['verdicts']['paper_rattler_fraction'])} the "
                           f"paper's, n̄ {_words(r['verdicts']['paper_mean_coordination'])} "
                           "the paper's)" for r in lower) or "none") + "."]
    if low:
        gap = low["rattler_fraction"] - doc["paper"]["rattler_fraction"]
        closing = [r["variant"] for r in doc["variants"] if r.get("closes_gap")
                   and r["variant"] != "baseline"]
        lines += ["", f"Carried to the lowest-I run ({low['run']}, I = "
                  f"{low['inertial_number']:.2g}: rattlers {100 * low['rattler_fraction']:.1f} ± "
                  f"{100 * low['rattler_fraction_sem']:.1f} %, n̄ {low['mean_coordination']:.3f} ± "
                  f"{low['mean_coordination_sem']:.3f}; the gap {100 * gap:.1f} points to the "
                  f"paper's ≈ {100 * doc['paper']['rattler_fraction']:.0f} %), assuming each "
                  "shift does not depend on I: a variant closes the gap when its projected "
                  "rattlers are consistent with (or below) the paper's and its projected n̄ is "
                  f"consistent with the paper's {doc['paper']['mean_coordination']}."]
        cen = doc.get("census_lowest_inertial")
        here = next((r for r in var if r["variant"] == "census gap 0.001 d"), None)
        if cen and here:
            lines.append(
                f"The projection is a guide, not a measurement: the census's shift, measured "
                f"on the lowest-I run's own graphs, is {100 * cen['d_rattler_fraction']:+.1f} ± "
                f"{100 * cen['d_rattler_fraction_sem']:.1f} points ({cen['source']}), against "
                f"{100 * here['d_rattler_fraction']:+.1f} here; a shift that comes from the "
                "flow's transient openings (the census, the settled recount) shrinks as I falls.")
        if closing:
            lines.append("Closes the gap without moving n̄ off the paper: "
                         + ", ".join(closing) + ".")
        else:
            lines.append("No variant closes the gap without moving n̄ off the paper.")
    return "\n".join(lines) + "\n"


def write_results(doc: dict, results: Path, command: str) -> None:
    """``results/summary.json``, ``section.md`` (the reports') and ``README.md``."""
    from granjax import io

    results.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(results / "summary.json", doc, indent=1)
    text = section(doc)
    io.atomic_write_text(results / "section.md", text)
    io.atomic_write_text(results / "README.md", "\n".join([
        "# The rattler gap: protocol variants at one inertial number", "",
        "Made by (the run folders are not committed; `summary.json` is what they gave):", "",
        "```", command, "```", "", text]))


def reproject(results: Path) -> int:
    """The committed variants of ``results`` (its summary.json) carried again to the lowest-I
    run of ``results/reproduce`` (:func:`project`): summary.json and section.md rewritten, and
    in README.md the old section replaced (its header, commands and readings kept, this
    command added)."""
    doc = json.loads((results / "summary.json").read_text())
    low = lowest_run(Path(__file__).resolve().parents[1])
    if low is None:
        raise SystemExit("rattler_variants: results/reproduce/analysis.json is missing")
    doc.pop("census_lowest_inertial", None)
    project(doc, low)
    from granjax import io

    old = (results / "section.md").read_text()
    readme = (results / "README.md").read_text()
    if old not in readme:
        raise SystemExit(f"rattler_variants: {results / 'README.md'} does not hold its "
                         "section.md; rewrite it with --summarize --results")
    text = section(doc)
    # README: its header, commands and readings kept (this command added), the section replaced
    start = readme.index("```")
    end = readme.index("```", start + 3)
    cmd = f"python experiments/rattler_variants.py --reproject --results {results.as_posix()}"
    if cmd not in readme[start:end]:
        readme = readme[:end].rstrip("\n") + "\n" + cmd + "\n" + readme[end:]
    io.atomic_write_json(results / "summary.json", doc, indent=1)
    io.atomic_write_text(results / "section.md", text)
    io.atomic_write_text(results / "README.md", readme.replace(old, text))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, nargs="?", default=None)
    p.add_argument("--assemblies", type=int, default=8)
    p.add_argument("--increment", type=float, default=4e-6,
                   help="strain per step (default 4e-6: I = 1.8e-3 at dt 0.2 t_c)")
    p.add_argument("--dt-ratio", type=float, default=0.2)
    p.add_argument("--settle-steps", type=int, default=20000)
    p.add_argument("--only", nargs="+", default=None,
                   help=f"run only these ('batch' = the baseline's batch and 'settled'; "
                        f"{', '.join(SCENE_VARIANTS)}, {', '.join(INDENTATION)})")
    p.add_argument("--summarize", action="store_true", help="only write summary.json")
    p.add_argument("--results", type=Path, default=None,
                   help="also write summary.json, section.md and README.md here")
    p.add_argument("--reproject", action="store_true",
                   help="only carry the variants in --results/summary.json to the committed "
                        "paper-scale report's lowest-I run again (no run folder needed)")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    if args.reproject:
        if args.results is None or not (args.results / "summary.json").exists():
            p.error("--reproject needs --results DIR holding a summary.json")
        return reproject(args.results)
    if args.out is None:
        p.error("the run folder OUT is required (except with --reproject)")
    if args.assemblies < 2:
        p.error(f"--assemblies = {args.assemblies} must be >= 2 (a standard error)")

    import jax

    jax.config.update("jax_enable_x64", True)
    base = _base(args)
    seeds = list(range(args.assemblies))
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.summarize:
        pk = packings(args.out, base, seeds)
        todo = args.only or ([BATCH] + list(SCENE_VARIANTS) + list(INDENTATION))
        for name in todo:
            print(f"rattler_variants: {name}", flush=True)
            if (args.out / name / "run.lock").exists() and not (args.out / name / DONE).exists():
                print(f"rattler_variants: {name} is running in another process; skipped",
                      flush=True)  # several processes may share OUT (a stale lock: rerun)
                continue
            if name == BATCH:
                run_batch(args.out, base, pk, seeds, args)
            elif name in SCENE_VARIANTS:
                run_scene_variant(args.out, name, base, pk, seeds, args)
            elif name in INDENTATION:
                run_indentation(args.out, name, base, pk, seeds, args)
            else:
                p.error(f"--only {name!r}: not a variant group")
    if (args.out / BATCH / DONE).exists():
        doc = summarize(args.out, args, args.assemblies)
        low = lowest_run(Path(__file__).resolve().parents[1])
        if low:
            project(doc, low)
        if args.results:
            cmd = (f"python experiments/rattler_variants.py {args.out.as_posix()} --assemblies "
                   f"{args.assemblies} --increment {args.increment:g} --dt-ratio "
                   f"{args.dt_ratio:g} --settle-steps {args.settle_steps} --results "
                   f"{args.results.as_posix()}")
            write_results(doc, args.results, cmd)
        for rec in doc["variants"]:
            print(rec["variant"], *(f"{k} {rec['d_' + k]:+.4f}±{rec['d_' + k + '_sem']:.4f}"
                                    for k in STATS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
