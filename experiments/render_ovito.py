"""Render a snapshot exported by ``granjax export --format lammps`` with OVITO (headless).

    granjax export RUN --format lammps --out EXPORT
    python experiments/render_ovito.py EXPORT/NAME.dump --out picture.png

Needs the ``ovito`` Python package (``pip install ovito``; not a granjax dependency; rendering
needs a Vulkan loader, e.g. Debian's ``libvulkan1 mesa-vulkan-drivers``). The disks are drawn
at their radii, translucent (small light, large darker), the contacts of
``NAME.contacts.dump`` as bonds of width proportional to the normal force (the force chains),
each bond through its minimum periodic image.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def render(atoms: Path, out: Path, width: int = 900) -> Path:
    """Render ``atoms`` (a ``.dump``) and the contacts beside it (``.contacts.dump``) to
    ``out`` (PNG, ``width`` pixels wide) with OVITO's Tachyon renderer."""
    from ovito.io import import_file
    from ovito.modifiers import LoadTrajectoryModifier
    from ovito.vis import TachyonRenderer, Viewport

    pipeline = import_file(str(atoms))
    contacts = LoadTrajectoryModifier()
    contacts.source.load(str(atoms.with_name(atoms.name.replace(".dump", ".contacts.dump"))),
                         columns=["Particle Identifiers.1", "Particle Identifiers.2",
                                  "fx", "fy", "fz", "p1", "p2", "p3"])
    pipeline.modifiers.append(contacts)

    def style(frame, data):
        particles = data.particles_
        kind = np.asarray(particles["Particle Type"])
        particles.create_property("Color", data=np.where(
            kind[:, None] == 1, [0.80, 0.84, 0.90], [0.55, 0.62, 0.74]))
        particles.create_property("Transparency", data=np.full(len(kind), 0.6))
        bonds = particles.bonds_
        pos = np.asarray(particles["Position"])[:, :2]
        cell = np.asarray(data.cell[:2, :2])
        topo = np.asarray(bonds["Topology"])
        d = pos[topo[:, 1]] - pos[topo[:, 0]]
        image = -np.round(d @ np.linalg.inv(cell).T).astype(int)
        bonds.create_property("Periodic Image", data=np.column_stack(
            [image, np.zeros(len(image), int)]))
        fn = np.hypot(np.asarray(bonds["fx"]), np.asarray(bonds["fy"]))
        bonds.create_property("Width", data=0.45 * fn / fn.max())
        bonds.create_property("Color", data=np.tile([0.75, 0.15, 0.10], (len(fn), 1)))

    pipeline.modifiers.append(style)
    pipeline.add_to_scene()
    data = pipeline.compute()
    data.cell.vis.line_width = 0.1
    lx, ly = float(data.cell[0, 0]), float(data.cell[1, 1])
    viewport = Viewport(type=Viewport.Type.Top)
    viewport.zoom_all()
    viewport.render_image(size=(width, int(width * ly / lx)), filename=str(out),
                          background=(1, 1, 1),
                          renderer=TachyonRenderer(ambient_occlusion=False,
                                                   antialiasing_samples=4))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("atoms", type=Path, help="NAME.dump written by granjax export")
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--width", type=int, default=900, help="image width in pixels")
    a = p.parse_args(argv)
    print(render(a.atoms, a.out, a.width))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
