"""Pages generated at build time from the code and the committed results (docs/generated/).

- ``generated/api/*.rst``: one autosummary page per public module, listing every public name
  (``__all__``, or the module's own public definitions where it has none);
- ``generated/paper.md``: each figure of the paper and Table 2, the command that makes it,
  and its numbers read from ``results/*/summary.json`` and ``results/*/figures/*.json``
  beside the paper's own (:mod:`granjax.paper`);
- ``generated/formats.md``: the snapshot format from :data:`granjax.io.SNAPSHOT_FIELDS`, the
  history columns from :data:`granjax.runs.HISTORY_COLUMNS`, the JSON Schemas shipped in
  ``granjax/io/schemas``;
- ``generated/notebooks/*.ipynb``: the notebooks, to be executed by myst-nb (or the copies a
  test run executed, when their code is the committed code: see the contributing page).

A docstring-quality check runs on every public name documented (``autodoc-process-docstring``):
a public name without a docstring is a warning, so ``-W`` fails the build.
"""

from __future__ import annotations

import importlib
import inspect
import json
import math
import re
from pathlib import Path

from sphinx.util import logging

LOG = logging.getLogger(__name__)
DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
GEN = DOCS / "generated"

#: The public modules of the API reference, in the order of the reference's contents.
API_MODULES = {
    "granjax.dem": "the DEM: scenes, stages, the loop, recorders, assemblies",
    "granjax.dem.assemblies": "a batch from given packings",
    "granjax.topology": "contact-network topology on host arrays",
    "granjax.entropy": "the entropy models and their solver",
    "granjax.io": "the data layer: snapshots, atomic writes, exports",
    "granjax.runs": "the run folder: history, snapshots' names, checkpoints, locks",
    "granjax.lammps": "the LAMMPS formats and the peer's runs",
    "granjax.trajectory": "GSD trajectories",
    "granjax.analysis": "statistics of runs: critical state, errors, the I -> 0 limit",
    "granjax.distributed": "several processes and hosts",
    "granjax.plotting": "the figures",
    "granjax.sensitivity": "derivatives through the DEM",
    "granjax.packings": "packings built in code (lattices)",
    "granjax.paper": "the paper's numbers",
    "granjax.config": "run.toml",
}


def public_names(module_name: str) -> list[str]:
    """``__all__`` of the module, else the public names it defines itself or in its private
    submodules (``granjax.topology._graph``; :mod:`granjax.runs`: ``granjax.io._runs``)."""
    mod = importlib.import_module(module_name)
    names = getattr(mod, "__all__", None)
    if names is not None:
        return list(names)
    homes = (module_name, "granjax.io._runs") if module_name == "granjax.runs" else (
        module_name,)
    source = inspect.getsource(mod)
    out = []
    for name, obj in vars(mod).items():
        if name.startswith("_") or inspect.ismodule(obj):
            continue
        owner = getattr(obj, "__module__", None)
        if not (inspect.isclass(obj) or inspect.isfunction(obj)) or owner is None:
            # constants: those the module assigns or re-exports by name
            if name.isupper() and re.search(rf"^{name}\b[^=\n]*=|\bas {name}\b", source, re.M):
                out.append(name)
            elif name.isupper() and module_name == "granjax.runs":
                out.append(name)
            continue
        if owner in homes or any(owner.startswith(h + "._") for h in homes):
            out.append(name)
    return out


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def _directive(module: str, name: str) -> list[str]:
    obj = getattr(importlib.import_module(module), name)
    full = f"{module}.{name}"
    if inspect.isclass(obj):
        kind = "autoexception" if issubclass(obj, BaseException) else "autoclass"
        return [f".. {kind}:: {full}", "   :members:", ""]
    if inspect.isfunction(obj) or inspect.isbuiltin(obj) or callable(obj) and hasattr(
            obj, "__wrapped__"):
        return [f".. autofunction:: {full}", ""]
    doc = _data_doc(module, name)
    if not doc:
        LOG.warning(f"{full}: a public constant without a #: comment", type="granjax",
                    subtype="docstring")
    plain_text_math(None, "data", full, obj, None, doc)
    return [f".. py:data:: {name}", f"   :module: {module}", "",
            *[f"   {line}" if line.strip() else "" for line in doc], ""]


def _data_doc(module: str, name: str) -> list[str]:
    """The ``#:`` comment of constant ``name`` of ``module``, read where it is assigned: the
    module itself, or the private module it is re-exported from."""
    from sphinx.pycode import ModuleAnalyzer

    mod = importlib.import_module(module)
    candidates = [module]
    exports = getattr(mod, "_EXPORTS", None)
    if exports and name in exports:
        candidates.append(f"{module}.{exports[name]}")
    source = inspect.getsource(mod)
    candidates += re.findall(rf"^from (granjax[\w.]*) import [^\n(]*\b{name}\b", source, re.M)
    candidates += [m.group(1) for m in re.finditer(  # a parenthesised import
        r"^from (granjax[\w.]*) import \((.*?)^\)", source, re.M | re.S)
        if re.search(rf"\b{name}\b", m.group(2))]
    candidates.append("granjax.io._runs")  # the run folder's names, re-exported elsewhere
    for cand in candidates:
        try:
            analyzer = ModuleAnalyzer.for_module(cand)
            docs = analyzer.find_attr_docs()
        except Exception:  # noqa: BLE001 -- a module without source: look further
            continue
        if ("", name) in docs:
            return list(docs[("", name)])
        group = _group_comment(analyzer.code, name)
        if group:
            return group
    return []


def _group_comment(code: str, name: str) -> list[str]:
    """The ``#:`` comment above a group of constants (``#: File names ...`` then one
    assignment a line), for a constant of the group that has none of its own."""
    lines = code.splitlines()
    at = next((i for i, line in enumerate(lines) if re.match(rf"{name}\s*(:[^=]*)?=", line)),
              None)
    if at is None:
        return []
    i = at - 1
    while i >= 0 and re.match(r"[A-Z][A-Z0-9_]*\s*(:[^=]*)?=", lines[i]):
        i -= 1
    doc = []
    while i >= 0 and lines[i].startswith("#:"):
        doc.insert(0, lines[i][2:].strip())
        i -= 1
    return doc + [""] if doc else []


def write_api() -> None:
    """One page per public module: its docstring, a summary table, then every public name
    (one page per module, not per name: the site stays quick to build)."""
    index = ["API reference", "=============", "",
             "Generated from the docstrings (autodoc): every public name of each module "
             "below, with its shapes and units as its docstring gives them. Arrays carry a "
             "leading batch axis ``B`` (assemblies) where a batch is meant; ``N`` is the "
             "disks, ``M`` the contacts; units are the reduced units of "
             ":doc:`/reference/units`.", "", ".. toctree::", "   :maxdepth: 1", ""]
    for module, what in API_MODULES.items():
        short = module.split(".", 1)[1]
        index.append(f"   {short}")
        names = sorted(public_names(module), key=str.lower)
        title = f"``{module}``: {what}"
        lines = [title, "=" * len(title), "", f".. automodule:: {module}", "   :no-members:",
                 "", f".. currentmodule:: {module}", "", ".. autosummary::",
                 "   :nosignatures:", ""]
        mod = importlib.import_module(module)
        lines += [f"   {n}" for n in names if inspect.isclass(getattr(mod, n))
                  or callable(getattr(mod, n))] + [""]
        for n in names:
            lines += _directive(module, n)
        _write(GEN / "api" / f"{short}.rst", "\n".join(lines) + "\n")
    _write(GEN / "api" / "index.rst", "\n".join(index) + "\n")


# --- the paper reproduced ---------------------------------------------------------------


def _load(path: Path):
    return json.loads(path.read_text(encoding="utf-8"))


def _fmt(x, digits: int = 3, sem=None, pct: bool = False) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    k, unit = (100.0, " %") if pct else (1.0, "")
    s = f"{k * x:.{digits}f}"
    if sem is not None:
        s += f" ± {k * sem:.{digits}f}"
    return s + unit


def _rows(table: list[tuple[str, ...]], head: tuple[str, ...]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in table]
    return out + [""]


SCALES = {"reproduce": "`--scale paper`", "reproduce-quick": "quick (the default)"}


def write_paper() -> None:
    from granjax import paper

    res = {name: _load(ROOT / "results" / name / "summary.json") for name in SCALES
           if (ROOT / "results" / name / "summary.json").exists()}
    figs = {name: {p.stem: _load(p) for p in (ROOT / "results" / name / "figures").glob("*.json")}
            for name in res}
    names = list(res)
    head = ("quantity", "paper", *[f"granjax, {SCALES[n]}" for n in names])

    def row(label, ref, key, digits=3, pct=False, sem=True, src=None):
        vals = []
        for n in names:
            doc = res[n] if src is None else figs[n].get(src, {})
            v = doc.get(key)
            s = doc.get(key + "_sem") if sem else None
            vals.append(_fmt(v, digits, s, pct))
        return (label, ref, *vals)

    def inertial(n):
        return f"{res[n]['scale']['inertial_number']:.2g}"

    L = ["# The paper reproduced", "",
         "granjax reproduces M. R. Kuhn, *Dense granular flow at the critical state: maximum "
         "entropy and topological disorder* (Donald P. Shiley School of Engineering, "
         "University of Portland; arXiv:1812.10322; see `CITATION.cff`). Each section below "
         "is one figure of the paper or its Table 2: the command that makes it, our figure, "
         "and its numbers beside the paper's.", "",
         "```{note}",
         "This page is generated when the documentation is built: every number of granjax "
         "on it is read from the committed `results/reproduce/summary.json` (paper scale), "
         "`results/reproduce-quick/summary.json` (quick scale) and their `figures/*.json`, "
         "and every number of the paper from `granjax.paper`. Nothing here is typed by hand; "
         "regenerate the results and rebuild to update it.",
         "```", "",
         "All of it at once:", "",
         "```sh",
         "granjax reproduce                   # the quick scale (the default)",
         "granjax reproduce --scale paper     # the paper's scale, the friction sweep, an I "
         "series",
         "```", "",
         "Each figure alone, from a `granjax shear` run folder `RUN` (one script per figure in "
         "`experiments/`, each `--run RUN --out results`). The runs behind the numbers: ",
         ""]
    for n in names:
        sc = res[n]["scale"]
        L.append(f"- {SCALES[n]}: {sc['assemblies']} assemblies × {sc['disks']} disks, strain "
                 f"increment {sc['increment']:g} per step, dt = {sc['dt']:.4g}, to "
                 f"{100 * sc['strain']:g} % strain, inertial number I = {inertial(n)} "
                 f"(`results/{n}/`).")
    L += ["", "The full report of each, with the verdicts and where and why our numbers "
          "differ, is `results/reproduce/report.md` (and `results/reproduce-quick/report.md`)."
          " The paper's numbers are quasi-static limits: every number here carries its "
          "inertial number, and the report extrapolates to I → 0.", ""]
    fig = "../../results/reproduce/figures"

    def image(name, alt):
        return [f"```{{image}} {fig}/{name}", f":alt: {alt}", ":width: 90%", "```", ""]

    # Fig. 1
    L += ["## Fig. 1: particle graphs", "", "```sh",
          "python experiments/fig1_particle_graphs.py --run RUN --out results", "```", ""]
    L += image("fig1a_initial.png", "the particle graph of the compacted packing")
    L += image("fig1b_steady.png", "the particle graph at the critical state")
    t = []
    for key, label in (("fig1a_initial", "compacted (strain 0)"),
                       ("fig1b_steady", "critical state")):
        t.append((f"load-bearing n̄, {label}", "—",
                  *[_fmt(figs[n]["fig1"][key]["mean_coordination"]) for n in names]))
        t.append((f"rattler fraction, {label}", "—",
                  *[_fmt(figs[n]["fig1"][key]["rattler_fraction"], 1, pct=True)
                    for n in names]))
    L += ["One assembly:", ""] + _rows(t, head)
    # Fig. 3
    L += ["## Fig. 3: stress and porosity", "", "```sh",
          "python experiments/fig3_stress_porosity.py --run RUN --out results", "```", ""]
    L += image("fig3_stress_porosity.png", "q/p and porosity against strain")
    t = [row("peak strain", f"{100 * paper.PEAK_STRAIN:g} %", "peak_strain", 1, pct=True),
         row("critical strain", f"{100 * paper.CRITICAL_STRAIN[0]:g}–"
             f"{100 * paper.CRITICAL_STRAIN[1]:g} %", "critical_strain", 1, pct=True),
         row("q/p at the critical state", "—", "q_over_p_critical"),
         row("porosity at the critical state", "—", "porosity_critical", 4)]
    L += _rows(t, head)
    # Fig. 4
    L += ["## Fig. 4: journal probabilities", "", "```sh",
          "python experiments/fig4_journal.py --run RUN --out results", "```", ""]
    L += image("fig4_journal.png", "journal probabilities against Model I")
    t = [row("H_l measured (journals pooled)", f"{paper.JOURNAL_ENTROPY:g}", "journal_entropy"),
         (f"H_l predicted (Model I at the reported n̄; paper at n̄ = "
          f"{paper.MEAN_COORDINATION:g})", f"{paper.MODEL1_ENTROPY:g}",
          *[_fmt(res[n]["model1_entropy"]) for n in names]),
         row("journal ⟨l⟩", "—", "journal_mean_l"),
         row("journal ⟨ΔM⟩", "—", "journal_mean_dm"),
         row("seed spread of H_l (one graph, 50 seeds)", f"< {100 * paper.SEED_SPREAD_ENTROPY:g} %",
             "journal_entropy_seed_spread", 2, pct=True, sem=False),
         row("seed spread of P_5,ΔM", f"< {100 * paper.SEED_SPREAD_P5:g} %",
             "journal_seed_spread_p5", 1, pct=True, sem=False)]
    L += _rows(t, head)
    # Fig. 5
    L += ["## Fig. 5: Model I against the DEM", "", "```sh",
          "python experiments/fig5_model1.py --run RUN --out results", "```", ""]
    L += image("fig5_model1.png", "P_l and P_n of the DEM against Model I")
    t = [row("load-bearing n̄", f"{paper.MEAN_COORDINATION:g}", "mean_coordination"),
         row("mean valence l̄", f"{paper.MEAN_VALENCE:g}", "mean_valence"),
         row("rattler fraction", f"≈ {100 * paper.RATTLER_FRACTION:g} %", "rattler_fraction", 1,
             pct=True)]
    L += _rows(t, head)
    # Fig. 8, 9
    L += ["## Figs. 8 and 9: Model II and the friction sweep", "", "```sh",
          "python experiments/fig8_9_model2_friction.py --run RUN --out results", "```", ""]
    L += image("fig8_model2.png", "P_n of the DEM against Model II")
    L += image("fig9_friction.png", "n̄ against the friction coefficient")
    t = [row("Model II n̄ at μ = 0.5", f"{paper.MODEL2_MEAN_COORDINATION:.2f}",
             "model2_mean_coordination", sem=False)]
    for i, side in enumerate(("small", "large")):
        t.append((f"Model II mean deficit, {side} disks (°)", "—",
                  *[_fmt(figs[n]["fig8"]["model2_mean_deficit_deg"][i], 1) for n in names]))
    L += _rows(t, head)
    for n in names:
        sw = res[n]["friction_sweep"]
        L += [f"n̄ against μ, {SCALES[n]} (I = {sw['inertial_number']:.2g}):", ""]
        L += _rows([(f"{mu:g}", _fmt(d, 3, s), _fmt(m)) for mu, d, s, m in
                    zip(sw["friction"], sw["dem"], sw["dem_sem"], sw["model2"], strict=True)],
                   ("μ", "DEM n̄", "Model II n̄"))
    # Fig. 10
    L += ["## Fig. 10: Model III", "", "```sh",
          "python experiments/fig10_model3.py --run RUN --out results", "```", ""]
    L += image("fig10_model3.png", "P_n of the DEM against Model III")
    # Table 2
    L += ["## Table 2: distances of the models from the DEM", "", "```sh",
          "python experiments/table2.py --run RUN --out results", "```", "",
          "The distance Σ P ln(P / P_DEM) of each model's P_n from the DEM's (Model III in "
          "its `" + str(res[names[0]]["model3_reading"]) + "` reading; see "
          ":doc:`/design`).", ""]
    t = []
    for m, label in (("model1", "Model I"), ("model2", "Model II"), ("model3", "Model III")):
        t.append((label, f"{paper.DISTANCES[m]:g}",
                  *[_fmt(res[n]["distances"][m], 4, res[n]["distances_sem"][m])
                    for n in names]))
    L += _rows(t, head)
    # deficits
    L += ["## Deficit angles", "", "```sh",
          "python experiments/deficit_angles.py --run RUN --out results", "```", ""]
    L += image("deficit_angles.png", "deficit angles by coordination number")
    t = [row("mean deficit, small disks (°)", f"{paper.DEFICIT_SMALL_DEG:g}",
             "deficit_small_deg", 1),
         row("mean deficit, large disks (°)", f"{paper.DEFICIT_LARGE_DEG:g}",
             "deficit_large_deg", 1)]
    L += _rows(t, head)
    # beyond: the limit
    L += ["## Beyond the paper: the quasi-static limit", "",
          "The critical-state statistics depend on the inertial number I; the reproduction "
          "runs an I series and fits x0 + a·I^b (`granjax.analysis`).", ""]
    L += image("quasistatic_limit.png", "n̄, rattlers and H_l against I")
    t = []
    for key, label, digits, pct, ref in (
            ("mean_coordination", "load-bearing n̄, I → 0", 3, False,
             f"{paper.MEAN_COORDINATION:g}"),
            ("rattler_fraction", "rattler fraction, I → 0", 1, True,
             f"≈ {100 * paper.RATTLER_FRACTION:g} %"),
            ("journal_entropy", "H_l, I → 0", 3, False, f"{paper.JOURNAL_ENTROPY:g}")):
        t.append((label, ref, *[_fmt(res[n].get("limit", {}).get(key, {}).get("x0"), digits,
                                     res[n].get("limit", {}).get(key, {}).get("se"), pct)
                                for n in names]))
    L += _rows(t, head)
    _write(GEN / "paper.md", "\n".join(L))


# --- file formats -------------------------------------------------------------------------

#: Units of history.csv's columns (checked against granjax.runs.HISTORY_COLUMNS).
HISTORY_UNITS = {
    "assembly": ("-", "the assembly's index in the batch (integer)"),
    "strain": ("-", "the stage's signed strain (biaxial: 1 − Lx/Lx0; simple shear: γ)"),
    "s11": ("kn", "stress σ11, force per length, compression positive"),
    "s22": ("kn", "stress σ22"),
    "p": ("kn", "mean stress (σ11 + σ22)/2"),
    "q_over_p": ("-", "(σ11 − σ22)/(σ11 + σ22)"),
    "porosity": ("-", "1 − (disk area)/(cell area)"),
    "contacts_per_disk": ("-", "2M/N over every disk"),
    "inertial_number": ("-", "I = ε̇ d̄ √(ρ/p)"),
    "s12": ("kn", "shear stress σ12 (< 0 where the shear strain is > 0)"),
    "shear_strain": ("-", "simple shear: γ; biaxial: Ly/Ly0 − Lx/Lx0"),
    "tau_over_p": ("-", "σ12/p"),
    "path_strain": ("-", "the accumulated path strain (a cyclic stage's Σ |Δ strain|)"),
}


def _schema_rows(schema: dict) -> list[tuple[str, str, str]]:
    rows = []
    req = set(schema.get("required", []))
    for key, prop in schema.get("properties", {}).items():
        typ = prop.get("type", "object" if "properties" in prop else "—")
        if isinstance(typ, list):
            typ = " or ".join(typ)
        desc = str(prop.get("description", "")).replace("|", "\\|").replace("\n", " ")
        rows.append((f"`{key}`" + (" (required)" if key in req else ""), str(typ), desc))
    return rows


def write_formats() -> None:
    from granjax import io, runs

    if set(HISTORY_UNITS) != set(runs.HISTORY_COLUMNS):
        raise RuntimeError("docs/_ext/granjax_docs.py: HISTORY_UNITS does not match "
                           f"granjax.runs.HISTORY_COLUMNS {runs.HISTORY_COLUMNS}")
    L = ["# File formats", "",
         "Generated from the package at build time: the snapshot table from "
         "{data}`granjax.io.SNAPSHOT_FIELDS`, history.csv's columns from "
         "{data}`granjax.runs.HISTORY_COLUMNS`, the JSON files from the JSON Schemas shipped "
         "in `granjax/io/schemas/`. `granjax validate PATH...` checks files and folders "
         "against the same declarations (one line per problem, `FILE: KEY: what is wrong`, "
         "exit 1 on any).", "",
         "Every JSON file granjax writes carries `format_version` "
         f"(today {io.JSON_FORMAT_VERSION}) at its top level; every snapshot a "
         f"`format_version` scalar (today {io.SNAPSHOT_FORMAT_VERSION}). Files written "
         "before the field existed are version 0 and still read; "
         "`python experiments/stamp_format_version.py DIR` adds it to JSON records.", "",
         "## The snapshot (`.npz`)", "",
         "One `.npz` per assembly and strain "
         "(`snapshots/a{assembly:03d}_strain{strain:.5f}.npz` in a run folder), written "
         "atomically by {func}`granjax.io.write_snapshot`, read and checked by "
         "{func}`granjax.topology.read_snapshot`. This is the seam between simulation and "
         "analysis: anything that writes these keys (granjax, a LAMMPS dump converted by "
         "{func}`granjax.lammps.from_lammps`, a hand-built lattice) can be analysed. Units are "
         "the reduced units of {doc}`/reference/units`.", ""]
    t = []
    for f in io.SNAPSHOT_FIELDS:
        shape = "(" + ", ".join(str(s) for s in f.shape) + ("," if len(f.shape) == 1 else "") \
            + ")"
        t.append((f"`{f.key}`", shape, f.dtype, f.unit, "yes" if f.required else "no",
                  f.meaning.replace("|", "\\|")))
    L += _rows(t, ("key", "shape", "dtype", "unit", "required", "meaning"))
    L += ["The contact force on j from i is `normal_force` · n + `tangential_force` · t, with "
          "n the unit branch vector i → j and t = (−n_y, n_x), as it acts at that step "
          "(damping included); the Coulomb cap holds for these values.", "",
          "## The run folder", "",
          "What `granjax shear --out DIR` writes ({mod}`granjax.runs`):", "",
          "- `run.toml`: the flags the run was made with (below); "
          "`granjax shear --config DIR/run.toml` repeats it;",
          "- `history.csv`: one row per assembly every 1e-3 of strain (below);",
          "- `snapshots/`: the snapshots (above), at the `--snapshots` strains;",
          "- `checkpoint.npz`, `checkpoint.prev.npz`: the state, checksummed "
          "(see {doc}`/guide/checkpoints`);",
          "- `run.json`, `compaction.json`: JSON records (below);",
          "- `run.lock`: held by the process writing the folder;",
          "- `trajectory/a*.gsd` with `--trajectory` (HOOMD's GSD, {mod}`granjax.trajectory`).",
          "", "### history.csv", "",
          "A header line of the column names, then one line per assembly per recorded step; "
          "`assembly` an integer, every other value the shortest text that reads back to the "
          "same float. Lines are only appended whole; a torn last line (a run killed "
          "mid-append) is ignored by {func}`granjax.runs.read_history`.", ""]
    L += _rows([(f"`{c}`", *HISTORY_UNITS[c]) for c in runs.HISTORY_COLUMNS],
               ("column", "unit", "meaning"))
    schemas = sorted((ROOT / "granjax" / "io" / "schemas").glob("*.json"))
    L += ["## JSON files and run.toml", ""]
    for path in schemas:
        schema = _load(path)
        title = schema.get("title", path.stem)
        L += [f"### {title}", "", str(schema.get("description", "")), "",
              f"Schema: `granjax/io/schemas/{path.name}`.", ""]
        rows = _schema_rows(schema)
        if rows:
            L += _rows(rows, ("key", "type", "meaning"))
        L += ["```json", path.read_text(encoding="utf-8").strip(), "```", ""]
    _write(GEN / "formats.md", "\n".join(L))


# --- notebooks ------------------------------------------------------------------------------


def _code(nb: dict) -> list[str]:
    return ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]


def write_notebooks() -> None:
    """Copy notebooks/*.ipynb to generated/notebooks/: the copy a test run executed
    (``.nbexec/NAME``, written by tests/test_notebooks.py) where its code is the committed
    code, else the committed notebook (executed by myst-nb)."""
    out = GEN / "notebooks"
    out.mkdir(parents=True, exist_ok=True)
    for src in sorted((ROOT / "notebooks").glob("*.ipynb")):
        nb = _load(src)
        executed = ROOT / ".nbexec" / src.name
        use = src
        if executed.exists():
            try:
                if _code(_load(executed)) == _code(nb):
                    use = executed
            except (OSError, ValueError, KeyError):
                pass
        LOG.info(f"granjax_docs: {src.name} from {use.relative_to(ROOT)}")
        doc = _load(use)
        if use is not src:  # already executed: myst-nb renders its outputs, runs nothing
            doc.setdefault("metadata", {}).setdefault("mystnb", {})["execution_mode"] = "off"
        _write(out / src.name, json.dumps(doc, indent=1, ensure_ascii=False) + "\n")


def generate(app) -> None:
    write_api()
    write_paper()
    write_formats()
    write_notebooks()


# --- docstring check --------------------------------------------------------------------


def check_docstring(app, what, name, obj, options, lines) -> None:
    """A public function or class without a docstring is a warning (``-W``: an error)."""
    if not name.startswith("granjax") or what not in ("function", "class", "exception"):
        return
    if not any(line.strip() for line in lines):
        LOG.warning(f"{name}: a public {what} without a docstring", type="granjax",
                    subtype="docstring")


_BAR = re.compile(r"(``.*?``|`[^`]*`)|(?<!\\)\|")


def plain_text_math(app, what, name, obj, options, lines) -> None:
    """The docstrings write math as plain text (``|t| <= Lx / 2``): a ``|`` there is not a
    reStructuredText substitution; escape it outside literals (a line block's leading ``|``
    stays)."""
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        if "|" in line and not (stripped.startswith(("| ", "+")) or stripped == "|"):
            lines[i] = _BAR.sub(lambda m: m.group(1) or "\\|", line)


def _exists(target: str) -> bool:
    """Whether ``target`` names an object of an imported granjax module (full or short)."""
    import sys

    parts = target.split(".")
    mods = [m for n, m in list(sys.modules.items()) if n.startswith("granjax") and m]
    if target.startswith("granjax."):
        for cut in range(len(parts), 1, -1):
            mod = sys.modules.get(".".join(parts[:cut]))
            if mod is None:
                continue
            obj = mod
            for part in parts[cut:]:
                obj = getattr(obj, part, None)
                if obj is None:
                    break
            return obj is not None
        return False
    for mod in mods:
        obj = mod
        for part in parts:
            obj = getattr(obj, part, None)
            if obj is None:
                break
        if obj is not None:
            return True
    return False


def resolve_internal(app, env, node, contnode):
    """Resolve a reference the public API cannot: see :func:`_resolve`; a name of an internal
    module that the reference does not document (``granjax.dem.neighbors.stage_spec``) is
    shown as plain text; a name that exists nowhere stays a warning (a stale docstring)."""
    found = _resolve(app, env, node, contnode)
    if found is not None:
        return found
    target = node.get("reftarget", "").lstrip("~.")
    if node.get("refdomain") == "py" and _exists(target):
        return contnode
    return None


def _resolve(app, env, node, contnode):
    """A reference to a name of an internal module (``granjax.dem.checkpoint.write``,
    ``granjax.dem.stages``) resolves to where the public API documents it: the same name in
    the public package (``granjax.dem.X``), or, for a module, the public package's page."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "").lstrip("~.")
    domain = env.get_domain("py")
    if "." not in target or not target.startswith("granjax."):
        # a short name: the one public name of that name, if there is exactly one
        short = target.rsplit(".", 1)[-1]
        found = [m + "." + short for m in API_MODULES if m + "." + short in domain.objects]
        if target.startswith("granjax.") or len(found) != 1 or (
                "." in target and not found[0].endswith(target)):
            return None
        return domain.resolve_xref(env, node.get("refdoc"), app.builder, "obj", found[0],
                                   node, contnode)
    parts = target.split(".")
    for cut in range(len(parts) - 1, 1, -1):
        package = ".".join(parts[:cut])
        if package not in API_MODULES and package.rsplit(".", 1)[0] not in API_MODULES:
            continue
        public = package if package in API_MODULES else package.rsplit(".", 1)[0]
        if node.get("reftype") == "mod":
            candidate, role = public, "mod"
        else:
            candidate, role = public + "." + ".".join(parts[cut:]), "obj"
        if candidate in domain.objects or (role == "mod" and candidate in domain.modules):
            return domain.resolve_xref(env, node.get("refdoc"), app.builder, role,
                                       candidate, node, contnode)
    return None


def no_inline_type(app, what, name, obj, options, lines) -> None:
    """Napoleon reads a property's first line ``Text: more`` as ``type: description`` (and
    writes ``:type: Text``); these docstrings are prose: put the text back where it was."""
    if what not in ("property", "attribute"):
        return
    for i, line in enumerate(lines):
        if line.startswith(":type: ") and " " in line[7:].strip():
            text = line[7:].strip()
            del lines[i]
            if i > 0 and not lines[i - 1].strip():
                del lines[i - 1]
            first = next((k for k, x in enumerate(lines) if x.strip()), 0)
            lines[first:first + 1] = [f"{text}: {lines[first]}" if lines else text]
            return


def cli_parser():
    """``granjax``'s parser for sphinx-argparse, its help texts escaped for reStructuredText
    (``trajectory/*.gsd`` is text, not emphasis)."""
    import argparse

    from granjax.cli import _build_parser

    parser = _build_parser()

    def escape(p):
        if p.description:
            p.description = p.description.replace("*", "\\*")
        for action in p._actions:
            if action.help:
                action.help = action.help.replace("*", "\\*")
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    escape(sub)
                for choice in action._choices_actions:
                    if choice.help:
                        choice.help = choice.help.replace("*", "\\*")

    escape(parser)
    return parser


def setup(app):
    app.connect("config-inited", lambda app, config: generate(app))
    app.connect("autodoc-process-docstring", no_inline_type, priority=600)
    app.connect("autodoc-process-docstring", plain_text_math)
    app.connect("autodoc-process-docstring", check_docstring)
    app.connect("missing-reference", resolve_internal)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
