"""Draw the layers of the house from the code's own imports: ``docs/images/layers.png``.

The layers are those of ``.importlinter`` (the contract ``make test`` checks); the arrows are the
imports between top-level packages that the code has today, read by grimp (import-linter's
graph library), test packages left out. An arrow that points down is drawn grey, one that points
up or sideways (a breach listed under ``ignore_imports``) red, with the number of importing
modules.

    python tools/draw_layers.py [--out docs/images/layers.png]
"""

from __future__ import annotations

import argparse
import configparser
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def layers(config: Path) -> list[list[str]]:
    """The layers of the ``layers`` contract, top first; siblings (``a | b``) share a layer."""
    cp = configparser.ConfigParser()
    cp.read(config, encoding="utf-8")
    raw = cp["importlinter:contract:layers"]["layers"]
    return [
        [p.strip() for p in line.split("|")] for line in raw.strip().splitlines() if line.strip()
    ]


def package_imports(packages: list[str]) -> Counter[tuple[str, str]]:
    """(importer package, imported package) -> how many modules of the first import the second,
    production modules only (no ``tests`` packages)."""
    import sys

    import grimp

    if str(REPO) not in sys.path:  # run as a script: the packages sit at the repository root
        sys.path.insert(0, str(REPO))
    g = grimp.build_graph(*packages, cache_dir=None)
    edges: Counter[tuple[str, str]] = Counter()
    for mod in g.modules:
        if ".tests" in mod or mod.endswith(".tests"):
            continue
        src = mod.split(".")[0]
        seen = set()
        for imp in g.find_modules_directly_imported_by(mod):
            dst = imp.split(".")[0]
            if dst != src and ".tests" not in imp and dst not in seen:
                seen.add(dst)
                edges[(src, dst)] += 1
    return edges


def draw(out: Path, config: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    lay = layers(config)
    level = {p: i for i, row in enumerate(lay) for p in row}
    pos: dict[str, tuple[float, float]] = {}
    for i, row in enumerate(lay):
        for j, p in enumerate(row):
            pos[p] = ((j + 1) / (len(row) + 1), 1.0 - (i + 0.5) / len(lay))
    edges = package_imports(list(level))
    fig, ax = plt.subplots(figsize=(9, 10))
    ax.set_axis_off()
    w, h = 0.16, 0.045
    breaches: list[str] = []
    for (a, b), n in sorted(edges.items()):
        down = level[b] > level[a]
        (xa, ya), (xb, yb) = pos[a], pos[b]
        arrow = FancyArrowPatch(
            (xa, ya - h / 2 if down else ya + h / 2 * (yb > ya) - h / 2 * (yb <= ya)),
            (xb, yb + h / 2 if down else yb - h / 2 * (yb > ya) + h / 2 * (yb <= ya)),
            arrowstyle="-|>", mutation_scale=12, lw=0.8 + 0.15 * n,
            color="0.55" if down else "tab:red",
            connectionstyle="arc3,rad=0.0" if down else "arc3,rad=0.35",
            zorder=1,
        )  # fmt: skip
        ax.add_patch(arrow)
        if not down:
            breaches.append(f"{a} -> {b} ({n})")
    for p, (x, y) in pos.items():
        ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h,
                                    boxstyle="round,pad=0.01", fc="#e8f1fb", ec="#2b6cb0",
                                    zorder=2))  # fmt: skip
        ax.text(x, y, p, ha="center", va="center", fontsize=11, zorder=3)
    if breaches:
        ax.text(0.99, 0.01, "breaches (#13):\n" + "\n".join(breaches), color="tab:red",
                fontsize=9, ha="right", va="bottom", transform=ax.transAxes)  # fmt: skip
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title("Layers of the house (top imports down); grey: imports that point down,\n"
                 "red: breaches listed in .importlinter (modules importing)", fontsize=10)  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "layers.png")
    ap.add_argument("--config", type=Path, default=REPO / ".importlinter")
    args = ap.parse_args(argv)
    print(draw(args.out, args.config))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
