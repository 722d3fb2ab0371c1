"""The outputs of a sweep, from its document alone: CSV tables, figures, ``report.md``.

``runs.csv`` has one row per run: the swept values, the seed, ``diverged``, ``kept`` and, for
every follower ``F``, ``F.settle_time`` (s, empty if unsettled), ``F.rms_tail_e0/e1`` and
``F.max_abs_e0/e1`` (m, and rad for ``l-phi`` or m for ``l-l``). ``cells.csv`` has one row per
grid cell: the swept values, ``runs``, ``kept``, ``keep_fraction`` and the worst-link tail-RMS
median and 90th percentile (:mod:`swarm.sim.sweep`). Figures: for one swept axis, curves of
the keep fraction and tail RMS against it (``curves.png``); for two, heatmaps of the keep
fraction and the median tail RMS (``heatmap.png``); for more, one heatmap of the first two axes
per combination of the others (``heatmap-1.png`` ...), up to :data:`MAX_FACETS`. Matplotlib
is imported only to draw them (:func:`pyplot`): a sweep that prints its cells needs none.
"""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
from rich import box
from rich.console import Console
from rich.table import Table

from swarm.rundata.outcome import kept

MAX_FACETS = 12  # heatmaps for a grid of three axes or more
MAX_ANNOTATED = 15  # cells per side up to which heatmaps print their values
MAX_REPORT_CELLS = 200  # rows of report.md's cells table (all of them are in cells.csv)


def axes_of(doc: dict[str, Any]) -> list[tuple[str, list[Any]]]:
    """The swept ``(path, values)`` in grid order, read back from the cells."""
    axes: dict[str, list[Any]] = {}
    for c in doc["cells"]:
        for path, v in c["params"].items():
            if v not in axes.setdefault(path, []):
                axes[path].append(v)
    return list(axes.items())


def second_unit(doc: dict[str, Any]) -> str:
    """Unit of every link's second error: rad (l-phi), m (l-l), or both."""
    schemes = {k["scheme"] for r in doc["runs"] for k in r["metrics"]["links"]}
    return {frozenset({"l-phi"}): "rad", frozenset({"l-l"}): "m"}.get(frozenset(schemes),
                                                                      "rad or m")


def runs_table(doc: dict[str, Any]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of ``runs.csv``."""
    paths = [p for p, _ in axes_of(doc)]
    followers = list(dict.fromkeys(k["follower"] for r in doc["runs"]
                                   for k in r["metrics"]["links"]))
    header = [*paths, "seed", "diverged", "kept"]
    for f in followers:
        header += [f"{f}.settle_time", f"{f}.rms_tail_e0", f"{f}.rms_tail_e1",
                   f"{f}.max_abs_e0", f"{f}.max_abs_e1"]
    rows = []
    for r in doc["runs"]:
        m = r["metrics"]
        links = {k["follower"]: k for k in m["links"]}
        row = [r["params"][p] for p in paths] + [r["seed"], m["diverged"], kept(m)]
        for f in followers:
            k = links.get(f)
            row += ([k["settle_time"], *k["rms_tail"], *k["max_abs"]] if k else [None] * 5)
        rows.append(row)
    return header, rows


def cells_table(doc: dict[str, Any]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of ``cells.csv``."""
    paths = [p for p, _ in axes_of(doc)]
    header = [*paths, "runs", "kept", "keep_fraction", "rms_tail_median_e0",
              "rms_tail_median_e1", "rms_tail_p90_e0", "rms_tail_p90_e1"]
    rows = [[c["params"][p] for p in paths]
            + [c["runs"], c["kept"], c["kept"] / c["runs"], *c["rms_tail_median"],
               *c["rms_tail_p90"]] for c in doc["cells"]]
    return header, rows


def write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    """A CSV file: ``true``/``false`` for booleans, empty for none, JSON for arrays and tables."""
    def text(v: Any) -> Any:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list | dict):
            return json.dumps(v)
        return "" if v is None else v

    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows([text(v) for v in row] for row in rows)


def write_outputs(doc: dict[str, Any], out: Path, title: str,
                  command: str | None = None) -> list[str]:
    """Write ``sweep.json``, ``runs.csv``, ``cells.csv``, the figures and ``report.md`` into
    ``out`` (an existing directory); returns the names written."""
    (out / "sweep.json").write_text(json.dumps(doc, indent=2) + "\n")
    write_csv(out / "runs.csv", *runs_table(doc))
    write_csv(out / "cells.csv", *cells_table(doc))
    figures, note = plot_sweep(doc, out, title)
    (out / "report.md").write_text(report(doc, title, figures, note, command))
    return ["sweep.json", "runs.csv", "cells.csv", *figures, "report.md"]


# ---- figures --------------------------------------------------------------------------------


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the file-only Agg backend, imported at the first figure (a
    second and more of start-up that printing a table does not need)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_sweep(doc: dict[str, Any], out: Path, title: str) -> tuple[list[str], str | None]:
    """The figures the grid's shape calls for; their file names, and why any were left out.

    Axes of one value are set, not swept: they go into the titles, not onto an axis.
    """
    axes = [a for a in axes_of(doc) if len(a[1]) > 1]
    title = _with_fixed(doc, title)
    if not axes:
        return [], "No axis takes more than one value: no figure (see the cells table)."
    if len(axes) == 1:
        plot_curves(doc, axes[0], out / "curves.png", title)
        return ["curves.png"], None
    if len(axes) == 2:
        plot_heatmap(doc, axes, {}, out / "heatmap.png", title)
        return ["heatmap.png"], None
    rest = list(itertools.product(*(vals for _, vals in axes[2:])))
    if len(rest) > MAX_FACETS:
        return [], (f"{len(axes)} axes: {len(rest)} heatmaps would be needed "
                    f"(at most {MAX_FACETS} are drawn); see cells.csv.")
    names = []
    for i, combo in enumerate(rest, 1):
        fixed = dict(zip((p for p, _ in axes[2:]), combo, strict=True))
        plot_heatmap(doc, axes[:2], fixed, out / f"heatmap-{i}.png", title)
        names.append(f"heatmap-{i}.png")
    return names, None


def plot_heatmap(doc: dict[str, Any], axes: list[tuple[str, list[Any]]],
                 fixed: dict[str, Any], path: Path, title: str) -> None:
    """Keep fraction and median tail RMS (e0, e1) over two axes, the others at ``fixed``.

    The RMS panels are coloured on the whole sweep's scales (:func:`rms_scales`), so that the
    heatmaps of different ``fixed`` values compare."""
    (py, ys), (px, xs) = axes
    grid = {(_key(c["params"][py]), _key(c["params"][px])): c for c in doc["cells"]
            if all(c["params"][p] == v for p, v in fixed.items())}
    cells = [[grid[(_key(y), _key(x))] for x in xs] for y in ys]
    keep = np.array([[c["kept"] / c["runs"] for c in row] for row in cells])
    counts = [[f"{c['kept']}/{c['runs']}" for c in row] for row in cells]
    med = np.array([[c["rms_tail_median"] for c in row] for row in cells]).transpose(2, 0, 1)
    unit = second_unit(doc)
    scales = rms_scales(doc)
    panels = [(keep, "keep fraction (numbers: kept/runs)",
               dict(cmap="RdYlGn", vmin=0.0, vmax=1.0), counts),
              (med[0], "median tail RMS e0 (m)", scales[0], _texts(med[0])),
              (med[1], f"median tail RMS e1 ({unit})", scales[1], _texts(med[1]))]
    plt = pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(5 + 1.6 * max(3, len(xs)), 1.6 + 0.45 * len(ys)
                                          + 2.2), squeeze=False)
    for ax, (z, label, style, texts) in zip(axs[0], panels, strict=True):
        im = ax.imshow(z, origin="lower", aspect="auto", **style)
        fig.colorbar(im, ax=ax, shrink=0.85)
        ax.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=45 if len(xs) > 6 else 0,
                      ha="right" if len(xs) > 6 else "center")
        ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
        ax.set_xlabel(px)
        ax.set_ylabel(py)
        ax.set_title(label, fontsize=10)
        if len(xs) <= MAX_ANNOTATED and len(ys) <= MAX_ANNOTATED:
            for (i, j), v in np.ndenumerate(z):
                ax.text(j, i, texts[i][j], ha="center", va="center", fontsize=8,
                        color=_ink(im, v))
    runs = doc["cells"][0]["runs"]
    where = ", ".join(f"{p} = {_label(v)}" for p, v in fixed.items())
    fig.suptitle(f"{title}: {runs} run(s) per cell" + (f"; {where}" if where else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curves(doc: dict[str, Any], axis: tuple[str, list[Any]], path: Path,
                title: str) -> None:
    """Keep fraction and tail RMS (median, 90th percentile) of e0 and e1 against one axis."""
    p, values = axis
    cells = {_key(c["params"][p]): c for c in doc["cells"]}
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    x = np.array(values, dtype=float) if numeric else np.arange(len(values))
    ordered = [cells[_key(v)] for v in values]
    keep = [c["kept"] / c["runs"] for c in ordered]
    plt = pyplot()
    fig, axs = plt.subplots(1, 3, figsize=(14, 4))
    axs[0].plot(x, keep, "o-")
    axs[0].set_ylim(-0.05, 1.05)
    axs[0].set_title("keep fraction", fontsize=10)
    for ax, j, unit in ((axs[1], 0, "m"), (axs[2], 1, second_unit(doc))):
        med = [c["rms_tail_median"][j] for c in ordered]
        p90 = [c["rms_tail_p90"][j] for c in ordered]
        ax.plot(x, med, "o-", label="median")
        ax.plot(x, p90, "s--", label="90th percentile")
        if min(med + p90) > 0 and max(med + p90) > 10 * min(med + p90):
            ax.set_yscale("log")
        ax.set_title(f"worst-link tail RMS e{j} ({unit})", fontsize=10)
        ax.legend(fontsize=8)
    for ax in axs:
        ax.set_xlabel(p)
        ax.grid(True, which="both", alpha=0.3)
        if not numeric:
            ax.set_xticks(x, [_label(v) for v in values])
    fig.suptitle(f"{title}: {ordered[0]['runs']} run(s) per point")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _with_fixed(doc: dict[str, Any], title: str) -> str:
    fixed = [f"{p} = {_label(v[0])}" for p, v in axes_of(doc) if len(v) == 1]
    return title + (f" ({', '.join(fixed)})" if fixed else "")


def short_names(paths: list[str]) -> dict[str, str]:
    """Each path's shortest tail of keys that no other path ends with (``kind`` for
    ``robots.r2.controller.kind``), for column headers."""
    out = {}
    for p in paths:
        segs = p.split(".")
        for k in range(1, len(segs) + 1):
            tail = ".".join(segs[-k:])
            if not any(q != p and (q == tail or q.endswith("." + tail)) for q in paths):
                break
        out[p] = tail
    return out


def rms_scales(doc: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Colour scales of the median tail RMS of e0 and of e1 over every cell of the sweep."""
    med = np.array([c["rms_tail_median"] for c in doc["cells"]], dtype=float).reshape(-1, 2)
    return _rms_scale(med[:, 0]), _rms_scale(med[:, 1])


def _rms_scale(z: np.ndarray) -> dict[str, Any]:
    """A log colour scale from the smallest to the largest finite value when they are positive
    and span a decade, else a linear one over that range."""
    ok = z[np.isfinite(z)]
    if not len(ok):
        return dict(cmap="viridis_r")
    if ok.min() > 0 and ok.max() > 10 * ok.min():
        from matplotlib.colors import LogNorm

        return dict(cmap="viridis_r", norm=LogNorm(ok.min(), ok.max()))
    return dict(cmap="viridis_r", vmin=float(ok.min()), vmax=float(ok.max()))


def _texts(z: np.ndarray) -> list[list[str]]:
    return [[f"{v:.2g}" for v in row] for row in z]


def _ink(im: Any, v: float) -> str:
    """Black or white text, whichever reads on the cell's colour."""
    r, g, b, _ = im.cmap(im.norm(v))
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"


def _key(v: Any) -> str:
    return json.dumps(v, sort_keys=True)


def _label(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return v if isinstance(v, str) else json.dumps(v)


# ---- report.md and the terminal -------------------------------------------------------------


def report(doc: dict[str, Any], title: str, figures: list[str], note: str | None = None,
           command: str | None = None) -> str:
    """``report.md``: the axes, the seeds, the cells table, the figures and the definitions."""
    axes, seeds = axes_of(doc), sorted({r["seed"] for r in doc["runs"]})
    n_kept = sum(c["kept"] for c in doc["cells"])
    unit = second_unit(doc)
    w = [f"# Sweep: {title}\n"]
    if command:
        w.append(f"Made with `{command}`.\n")
    w.append(f"{len(doc['cells'])} cell(s) x {len(seeds)} seed(s) = {len(doc['runs'])} runs "
             f"(seeds {seeds[0]}..{seeds[-1]}); {n_kept} of them kept the formation.\n")
    w.append("## Axes\n\n| path | values |\n|---|---|")
    w += [f"| `{p}` | {', '.join(_label(v) for v in vals)} |" for p, vals in axes]
    w.append("\n## Cells\n")
    head = [p for p, _ in axes] + ["runs", "kept", "median tail RMS (m, " + unit + ")",
                                   "p90 tail RMS (m, " + unit + ")"]
    w.append("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for c in doc["cells"][:MAX_REPORT_CELLS]:
        w.append("| " + " | ".join(
            [_label(c["params"][p]) for p, _ in axes]
            + [str(c["runs"]), str(c["kept"]), _pair(c["rms_tail_median"]),
               _pair(c["rms_tail_p90"])]) + " |")
    if len(doc["cells"]) > MAX_REPORT_CELLS:
        w.append(f"\n(first {MAX_REPORT_CELLS} of {len(doc['cells'])} cells; all in cells.csv)")
    w.append("\n## Figures\n")
    w += [f"![{f}]({f})\n" for f in figures]
    if note:
        w.append(note + "\n")
    w.append(
        "## Definitions\n\n"
        "- A run **keeps the formation** if it did not diverge and every link settled (stayed "
        "within 0.05 m and 0.05 rad to the end).\n"
        "- A run's **tail RMS** is its worst link's, component by component: e0 the largest "
        "distance error's (m), e1 the largest second error's (rad for l-phi, m for l-l), "
        "over the last 10 s (the second half of runs shorter than 20 s).\n"
        "- A cell's median and 90th percentile are over all its runs, diverged ones included.\n"
        "- Files: `runs.csv` (one row per run, every link), `cells.csv` (one row per cell), "
        "`sweep.json` (every run's metrics document).\n")
    return "\n".join(w)


def print_cells(doc: dict[str, Any], title: str, console: Console | None = None) -> None:
    """The cells as a table on the terminal."""
    console = console or Console()
    axes = [a for a in axes_of(doc) if len(a[1]) > 1]
    names = short_names([p for p, _ in axes])
    caption = "; ".join([f"{names[p]}: {p}" for p, _ in axes if names[p] != p]
                        + [f"tail RMS of the worst link, e0 in m, e1 in {second_unit(doc)}"])
    table = Table(title=_with_fixed(doc, title), box=box.SIMPLE_HEAD, pad_edge=False,
                  caption=caption)
    for col in [names[p] for p, _ in axes] + ["kept", "median tail RMS", "p90 tail RMS"]:
        table.add_column(col, justify="right", no_wrap=True)
    for c in doc["cells"]:
        table.add_row(*[_label(c["params"][p]) for p, _ in axes],
                      f"{c['kept']}/{c['runs']}", _pair(c["rms_tail_median"]),
                      _pair(c["rms_tail_p90"]))
    console.print(table)


def _pair(p: list[float]) -> str:
    return ", ".join(f"{x:.4f}" if x == 0 or 1e-3 <= abs(x) < 100 else f"{x:.3g}" for x in p)
