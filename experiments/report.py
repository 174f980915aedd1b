"""Tables and figures of the experiments: Markdown, JSON and PNG from the cells' passes."""

from __future__ import annotations

import json
import logging
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments.runner import CellResult

log = logging.getLogger(__name__)

TOOLS = ("stamping", "spraying")


def cell_tools(r: CellResult) -> tuple[str, ...]:
    return TOOLS if r.cell.base.tool == "both" else (r.cell.base.tool,)


def treated(r: CellResult, tool: str | None = None) -> tuple[int, int]:
    """(treated, weeds in reach) of a cell over its passes, for one tool or the cell's tools."""
    tools = cell_tools(r) if tool is None else (tool,)
    n = sum(int(p["table5"][t]["treated"]) for p in r.passes for t in tools)
    total = sum(int(p["table5"][t]["total"]) for p in r.passes for t in tools)
    return n, total


def budget(r: CellResult, tool: str | None = None) -> Counter[str]:
    """Outcome counts of the weeds in reach (the loss budget), summed over the passes.

    ``outside_view`` (beside camera 1's view, not in Table 5) is left out: the counts add up to
    the Table 5 totals."""
    tools = cell_tools(r) if tool is None else (tool,)
    out: Counter[str] = Counter()
    for p in r.passes:
        for outcome, c in ((p.get("loss_budget") or {}).get("outcomes") or {}).items():
            if outcome != "outside_view":
                out[outcome] += sum(int(c.get(t, 0)) for t in tools)
    return +out


def outside_view(r: CellResult) -> int:
    """Weeds in reach of a tool but beside camera 1's view (never seen, not in Table 5)."""
    tools = cell_tools(r)
    return sum(
        int(((p.get("loss_budget") or {}).get("outcomes") or {}).get("outside_view", {}).get(t, 0))
        for p in r.passes
        for t in tools
    )


def shot_outcomes(r: CellResult) -> Counter[str]:
    out: Counter[str] = Counter()
    for p in r.passes:
        out.update({k: int(v) for k, v in (p.get("shots", {}).get("outcomes") or {}).items()})
    return +out


def crops_damaged(r: CellResult) -> tuple[int, int]:
    d = sum(int(p["crop_damage"]["damaged"]) for p in r.passes)
    return d, sum(int(p["crop_damage"]["total"]) for p in r.passes)


def stamp_bound(r: CellResult) -> tuple[int, int] | None:
    """(stampable, weeds) of the stamped weeds of a cell with perfect knowledge of the stems
    (``vision.control_bound``), or None when no pass has it."""
    got = [p["stamp_bound"] for p in r.passes if p.get("stamp_bound")]
    if not got or not sum(int(b["total"]) for b in got):
        return None
    return sum(int(b["stampable"]) for b in got), sum(int(b["total"]) for b in got)


def untreatable(r: CellResult) -> int:
    """Weeds of a cell not treated whose stem lies too near a crop's for any shot centred on it
    (``sim.loss_budget.WeedOutcome.untreatable``)."""
    return sum(int((p.get("loss_budget") or {}).get("untreatable") or 0) for p in r.passes)


def _pct(n: int, total: int) -> str:
    return f"{100.0 * n / total:.1f} %" if total else "-"


def cell_row(r: CellResult) -> dict[str, Any]:
    n, total = treated(r)
    d, crops = crops_damaged(r)
    first = r.passes[0] if r.passes else {}
    return {
        "experiment": r.cell.experiment,
        "label": r.cell.label,
        "params": r.cell.params,
        "passes": len(r.passes),
        "seeds": [p["spec"]["seed"] for p in r.passes],
        "treated": n,
        "weeds_in_reach": total,
        "rate": n / total if total else None,
        "enough_weeds": total >= r.cell.min_weeds,
        "crops_damaged": d,
        "crops": crops,
        "loss_budget": dict(sorted(budget(r).items())),
        "stamp_bound": stamp_bound(r),
        "untreatable": untreatable(r),
        "outside_view": outside_view(r),
        "shots": dict(sorted(shot_outcomes(r).items())),
        "frame_rate_hz": first.get("frame_rate_hz"),
        "resolution_px": first.get("resolution_px"),
        "wall_s": round(sum(float(p.get("wall_s", 0.0)) for p in r.passes), 1),
    }


def _losses_text(b: Counter[str]) -> str:
    lost = {k: v for k, v in b.items() if k != "treated" and v}
    return ", ".join(f"{k} {v}" for k, v in sorted(lost.items(), key=lambda kv: -kv[1])) or "none"


def table5_markdown(results: Sequence[CellResult], experiment: str = "table5") -> str:
    """Rows terrain, columns speed, one block per tool, as in the paper's Table 5."""
    rs = [r for r in results if r.cell.experiment == experiment]
    if not rs:
        return ""
    speeds = sorted({float(r.cell.params["speed_mps"]) for r in rs})
    lines = []
    for tool in TOOLS:
        lines.append(f"| {tool} | " + " | ".join(f"{v:g} m/s" for v in speeds) + " |")
        lines.append("|---|" + "---|" * len(speeds))
        for terrain in ("flat", "rough"):
            cells = []
            for v in speeds:
                hit = [
                    r
                    for r in rs
                    if r.cell.params["tool"] == tool
                    and r.cell.params["terrain"] == terrain
                    and float(r.cell.params["speed_mps"]) == v
                ]
                if not hit or not hit[0].passes:
                    cells.append("-")
                    continue
                n, total = treated(hit[0])
                cells.append(f"{n}/{total} ({_pct(n, total)})")
            lines.append(f"| {terrain} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def budget_markdown(results: Sequence[CellResult]) -> str:
    lines = [
        "| cell | treated | bound | untreatable | crops damaged | where the others were lost | shots |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        if not r.passes:
            continue  # not run (yet): the tables above show it as -
        n, total = treated(r)
        d, crops = crops_damaged(r)
        shots = ", ".join(f"{k} {v}" for k, v in sorted(shot_outcomes(r).items())) or "-"
        flag = "" if total >= r.cell.min_weeds else f" (fewer than {r.cell.min_weeds})"
        sb = stamp_bound(r)
        bound = f"{sb[0]}/{sb[1]}" if sb else "-"
        lines.append(
            f"| {r.cell.label} | {n}/{total}{flag} ({_pct(n, total)}) | {bound} | "
            f"{untreatable(r)} | {d}/{crops} | {_losses_text(budget(r))} | {shots} |"
        )
    lines.append("")
    lines.append(
        "bound: the stamped weeds that any controller could stamp, knowing every stem exactly "
        "(both ranks, the PLC's cylinder cycle; no crops, no prediction error). untreatable: "
        "weeds lost whose stem lies within the crop heart radius + the bolt radius of a crop's "
        "stem (no shot centred on them spares the crop)."
    )
    return "\n".join(lines)


def table6_markdown(results: Sequence[CellResult]) -> str:
    """Per growth stage: weeds in reach, detected, kept by the Bayes filter, tracked to a tool,
    treated (the paper's Table 6 columns, counted per weed from the loss budget)."""
    rs = [r for r in results if r.cell.experiment in ("table6", "learned")]
    if not rs:
        return ""
    lost_detect = ("never_detected", "merged")
    lines = [
        "| cell | detection | Bayes filter | tracker | treatment |",
        "|---|---|---|---|---|",
    ]
    for r in rs:
        b = budget(r)
        total = sum(b.values())
        det = total - sum(b[k] for k in lost_detect)
        bayes = det - b["labelled_crop"]
        tracked = bayes - b["no_track"]
        n = b["treated"]
        lines.append(
            f"| {r.cell.label} | {det}/{total} | {bayes}/{total} | {tracked}/{total} | "
            f"{n}/{total} |"
        )
    return "\n".join(lines)


def tracking_markdown(points: Sequence[dict[str, Any]]) -> str:
    if not points:
        return ""
    lines = [
        "| figure | stage | terrain | speed | intra-camera RMSE | hand-over RMSE | hand-overs |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in points:
        lines.append(
            f"| {p['figure']} | {p['stage']} | {p['terrain']} | {p['speed_mps']:g} m/s | "
            f"{p['intra_rmse_px']:.2f} px | {p['handover_rmse_px']:.2f} px | {p['handovers']} |"
        )
    return "\n".join(lines)


def write(
    results: Sequence[CellResult],
    tracking: Sequence[dict[str, Any]],
    out_dir: Path,
    header: str,
) -> dict[str, Path]:
    """Write ``experiments.md``, ``experiments.json`` and the PNG figures; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = [cell_row(r) for r in results]
    paths = {"json": out_dir / "experiments.json", "md": out_dir / "experiments.md"}
    paths["json"].write_text(
        json.dumps({"cells": rows, "tracking": list(tracking)}, indent=1, sort_keys=True),
        encoding="utf-8",
    )
    parts = [header]
    for title, body in (
        (
            "Table 5: treatment rates (crops and weeds, 4-leaf, truth detector)",
            table5_markdown(results),
        ),
        (
            "Table 5, the paper's set-up: isolated leaves, no crops",
            table5_markdown(results, "leaves"),
        ),
        ("Table 6: per growth stage", table6_markdown(results)),
        ("Tracking error (Figs. 11-13)", tracking_markdown(tracking)),
        ("Loss budget of every cell", budget_markdown(results)),
    ):
        if body:
            parts += [f"## {title}", "", body, ""]
    paths["md"].write_text("\n".join(parts), encoding="utf-8")
    paths.update(_figures(results, tracking, out_dir))
    return paths


def _figures(
    results: Sequence[CellResult], tracking: Sequence[dict[str, Any]], out_dir: Path
) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out: dict[str, Path] = {}
    for experiment in ("table5", "leaves"):
        rs = [r for r in results if r.cell.experiment == experiment]
        if not rs:
            continue
        fig, ax = plt.subplots(figsize=(7, 4))
        for tool in TOOLS:
            for terrain, ls in (("flat", "-"), ("rough", "--")):
                pts = sorted(
                    (float(r.cell.params["speed_mps"]), treated(r))
                    for r in rs
                    if r.cell.params["tool"] == tool and r.cell.params["terrain"] == terrain
                )
                pts = [(v, 100.0 * n / t) for v, (n, t) in pts if t]
                if pts:
                    ax.plot(*zip(*pts, strict=True), ls, marker="o", label=f"{tool} {terrain}")
        ax.set_xlabel("speed [m/s]")
        ax.set_ylabel("weeds in reach treated [%]")
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(f"{experiment}: treatment rate against speed")
        fig.tight_layout()
        out[f"{experiment}_png"] = out_dir / f"{experiment}.png"
        fig.savefig(out[f"{experiment}_png"], dpi=90)
        plt.close(fig)
    if results:
        fig, ax = plt.subplots(figsize=(10, 0.32 * len(results) + 1.5))
        kinds = sorted({k for r in results for k in budget(r)} - {"treated"})
        labels = [r.cell.label for r in results]
        left = [0.0] * len(results)
        for k in ["treated", *kinds]:
            vals = []
            for r in results:
                b = budget(r)
                total = sum(b.values())
                vals.append(100.0 * b[k] / total if total else 0.0)
            ax.barh(labels, vals, left=left, label=k)
            left = [a + b for a, b in zip(left, vals, strict=True)]
        ax.set_xlabel("weeds in reach [%]")
        ax.invert_yaxis()
        ax.legend(fontsize=7, ncol=3, loc="lower left", bbox_to_anchor=(0, 1.0))
        fig.tight_layout()
        out["budget_png"] = out_dir / "loss_budget.png"
        fig.savefig(out["budget_png"], dpi=90)
        plt.close(fig)
    if tracking:
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
        for ax, (fig_name, key) in zip(
            axes, (("stage", "stage"), ("terrain", "terrain"), ("speed", "speed_mps")), strict=True
        ):
            pts = [p for p in tracking if p["figure"] == fig_name]
            xs = [str(p[key]) for p in pts]
            ax.plot(xs, [p["intra_rmse_px"] for p in pts], "o-", label="intra-camera")
            ax.plot(xs, [p["handover_rmse_px"] for p in pts], "s--", label="hand-over")
            ax.set_xlabel(key)
            ax.set_ylabel("RMSE [px, full resolution]")
            ax.grid(alpha=0.3)
            ax.legend()
        fig.tight_layout()
        out["tracking_png"] = out_dir / "tracking.png"
        fig.savefig(out["tracking_png"], dpi=90)
        plt.close(fig)
    return out
