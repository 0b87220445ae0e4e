"""``granhydro render OUTDIR``: an offscreen pyvista picture of one field of one snapshot.

Picks a snapshot of ``OUTDIR/fields.pvd`` (``--time last``, or the one nearest to
``--time T``, physical time, or scaled time with ``--scaled``), colours the cells by
``--field`` (default ``phi``; a vector is shown by its magnitude) and saves
``OUTDIR/render_<field>_<step>.png`` (or ``--out FILE.png``).  The picture has axes
with tick labels in sigma, a scale bar of a round length, and a title with the physical
time t (code units sigma sqrt(m/eps)) and the HCS scaled time s (units 1/nu_H).  A
``--time`` outside the series' range is refused.  Rendering is offscreen (VTK's EGL or
OSMesa path when there is no display).
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from ..cliutil import UsageError


def add_parser(sub):
    p = sub.add_parser("render", help="offscreen picture (PNG) of one field of a snapshot (pyvista)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("outdir", metavar="OUTDIR", help="a run's output folder (holds fields.pvd)")
    p.add_argument("--field", default="phi", help="cell array to show (default phi; vectors by magnitude)")
    p.add_argument("--time", default="last", metavar="last|T",
                   help="snapshot: 'last' (default) or the one nearest to time T (code units; see --scaled)")
    p.add_argument("--scaled", action="store_true", help="read --time T as the HCS scaled time s")
    p.add_argument("--series", default="fields", help="series name: OUTDIR/<series>.pvd (default fields)")
    p.add_argument("--out", metavar="FILE.png", default=None, help="picture path (default OUTDIR/render_<field>_<step>.png)")
    p.add_argument("--size", default="1000x800", metavar="WxH", help="picture size in pixels (default 1000x800)")
    p.set_defaults(func=run)
    return p


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size {text!r} must be WIDTHxHEIGHT in pixels, e.g. 1000x800") from None
    if not (16 <= w <= 8000 and 16 <= h <= 8000):
        raise UsageError(f"--size {text!r}: width and height must be in 16..8000 pixels")
    return w, h


def choose_entry(entries, when: str, scaled: bool):
    """The ``PVDEntry`` for ``--time`` (``last`` or a number: nearest time / scaled time)."""
    if not entries:
        raise UsageError("the series holds no snapshot yet")
    if when == "last":
        return entries[-1]
    try:
        T = float(when)
    except ValueError:
        raise UsageError(f"--time {when!r} must be 'last' or a number (time in code units)") from None
    if not math.isfinite(T):
        raise UsageError(f"--time {when!r} must be finite")
    key = (lambda e: e.scaled_time) if scaled else (lambda e: e.time)
    lo, hi = min(key(e) for e in entries), max(key(e) for e in entries)
    slack = 1e-9 * max(abs(lo), abs(hi), 1e-300)
    if not (lo - slack <= T <= hi + slack):
        what = "scaled time s" if scaled else "time t (code units)"
        raise UsageError(f"--time {when!r} is outside the series: its snapshots span {what} {lo:.6g} to {hi:.6g}")
    return min(entries, key=lambda e: (abs(key(e) - T), e.step))


def scale_bar_length(span: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) of about a quarter of ``span`` (sigma)."""
    if not (span > 0 and math.isfinite(span)):
        return 1.0
    target = span / 4.0
    e = 10.0 ** math.floor(math.log10(target))
    return max((m * e for m in (1.0, 2.0, 5.0) if m * e <= target), default=e)


def build_plotter(vtr: Path, field: str, size=(1000, 800), title: str | None = None):
    """The offscreen pyvista ``Plotter`` of ``render`` (field, axes in sigma, scale bar, title), not yet saved."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    pv.OFF_SCREEN = True
    grid = pv.read(vtr)
    if field not in grid.cell_data:
        raise UsageError(f"--field {field!r} is not in {vtr.name}; cell arrays: {', '.join(grid.cell_data.keys())}")
    flat = grid.bounds[5] - grid.bounds[4] == 0.0
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    plotter.set_background("white")
    mesh = grid if flat else grid.slice_orthogonal()
    plotter.add_mesh(mesh, scalars=field, preference="cell", cmap="viridis", show_edges=False,
                     scalar_bar_args={"title": field, "color": "black", "vertical": True,
                                      "position_x": 0.86, "position_y": 0.2, "height": 0.6, "width": 0.06})
    if not flat:
        plotter.add_mesh(grid.outline(), color="black")
    dim = int(grid.field_data["dimension"][0]) if "dimension" in grid.field_data else (2 if flat else 3)
    x0, x1, y0, y1, z0, z1 = grid.bounds
    plotter.show_bounds(grid=False, location="outer", color="black", xtitle="x [sigma]", ytitle="y [sigma]",
                        ztitle="z [sigma]", show_yaxis=dim >= 2, show_zaxis=dim >= 3, fmt="%.4g", font_size=10)
    bar = scale_bar_length(x1 - x0)
    above = y1 + 0.07 * (y1 - y0)
    plotter.add_ruler([x0, above, z1], [x0 + bar, above, z1], title=f"scale: {bar:g} sigma", show_labels=False,
                      label_color="black", tick_color="black")
    if title:
        plotter.add_text(title, position="upper_edge", font_size=10, color="black")  # centred: not clipped at the left
    if flat:
        plotter.view_xy()
    else:
        plotter.view_isometric()
    plotter.reset_camera()
    return plotter


def render(vtr: Path, field: str, png: Path, size=(1000, 800), title: str | None = None) -> Path:
    """Render the cell array ``field`` of ``vtr`` offscreen to ``png`` (atomic); return ``png``."""
    from ..output import atomic_path

    plotter = build_plotter(vtr, field, size, title)
    with atomic_path(png) as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()
    return png


def run(args) -> int:
    from ..output import PVDSeries

    outdir = Path(args.outdir)
    pvd = outdir / f"{args.series}.pvd"
    if not outdir.is_dir():
        raise UsageError(f"OUTDIR {str(outdir)!r} is not a folder")
    if not pvd.is_file() and (outdir / f"{args.series}.xdmf").is_file():
        raise UsageError(f"{pvd} not found: this run wrote an XDMF series (output.format = xdmf); "
                         f"render reads .pvd series: open {outdir / (args.series + '.xdmf')} in ParaView")
    if not pvd.is_file():
        raise UsageError(f"{pvd} not found: OUTDIR must be a run's output folder with a VTK series")
    size = _parse_size(args.size)
    if args.out is not None and not str(args.out).endswith(".png"):
        raise UsageError(f"--out {args.out!r} must end in .png")
    entry = choose_entry(PVDSeries.read(pvd), args.time, args.scaled)
    vtr = outdir / entry.file
    if not vtr.is_file():
        raise UsageError(f"{vtr} listed in {pvd.name} is missing")
    png = Path(args.out) if args.out else outdir / f"render_{args.field}_{entry.step:09d}.png"
    title = (f"{args.field}   step {entry.step}   t = {entry.time:.6g} sigma (m/eps)^1/2   "
             f"scaled time s = {entry.scaled_time:.6g} (1/nu_H)")
    render(vtr, args.field, png, size, title)
    if args.time != "last":  # the nearest snapshot: say which one it was
        print(f"granhydro render: the snapshot nearest to {'s' if args.scaled else 't'} = {args.time}: step {entry.step}, "
              f"t = {entry.time:.6g}, s = {entry.scaled_time:.6g}", file=sys.stderr)
    print(png)
    return 0
