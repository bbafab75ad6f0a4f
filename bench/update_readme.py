"""Copy the measured tables from bench/results into README.md, between the bench markers.

Usage (after the bench/*.sh and bench/*.py runs): .venv/bin/python bench/update_readme.py
"""

from __future__ import annotations

import json
import re
from pathlib import Path

RESULTS = Path("bench/results")
README = Path("README.md")


def section(markdown: str, title: str) -> str:
    """The body of the '### title' block of a table.md, without its heading."""
    for block in markdown.split("### ")[1:]:
        if block.startswith(title):
            return block.split("\n", 1)[1].strip()
    raise SystemExit(f"{RESULTS / 'table.md'} has no section {title!r}; run ./bench/stitch.sh first")


def real_table(rows: list[dict]) -> str:
    """Real sets as columns: PSNR / SSIM per method."""
    real = [r for r in rows if r["group"].startswith("real")]
    sets = list(dict.fromkeys(r["set"] for r in real))
    methods = list(dict.fromkeys(r["method"] for r in real))
    lines = ["| method | " + " | ".join(sets) + " |", "|---|" + "---|" * len(sets)]
    for method in methods:
        cells = []
        for name in sets:
            found = [r for r in real if r["set"] == name and r["method"] == method]
            if not found:
                cells.append("n/a")
            elif not found[0]["success"]:
                cells.append("failed")
            elif found[0]["psnr"] is None:
                cells.append("ok, no warps to score")
            else:
                cells.append(f"{found[0]['psnr']:.2f} / {found[0]['ssim']:.3f}")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fill(readme: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- bench:{name} -->\n)(?:.*?\n)?(<!-- /bench:{name} -->)", re.S)
    if not pattern.search(readme):
        raise SystemExit(f"README.md has no <!-- bench:{name} --> markers")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), readme)


def main() -> None:
    readme = README.read_text()
    for prefix, folder in (("", RESULTS), ("svudis-", RESULTS / "svudis")):
        if not (folder / "table.md").is_file():
            continue
        table = (folder / "table.md").read_text()
        rows = json.loads((folder / "results.json").read_text())
        readme = fill(
            readme, prefix + "synthetic" if prefix == "" else "svudis", section(table, "synthetic (all N)")
        )
        readme = fill(readme, prefix + "per-n", section(table, "synthetic, by camera count"))
        readme = fill(readme, prefix + "real", real_table(rows))
    for name in ("ablation", "steps"):
        folder = RESULTS / name
        if (folder / "table.md").is_file():
            readme = fill(readme, name, section((folder / "table.md").read_text(), "synthetic (all N)"))
            readme = fill(
                readme, name + "-real", real_table(json.loads((folder / "results.json").read_text()))
            )
    for name in ("geometry", "speed", "graph", "video", "render", "alignment_bound"):
        if (RESULTS / f"{name}.md").is_file():
            readme = fill(readme, name, (RESULTS / f"{name}.md").read_text().strip())
    README.write_text(readme)
    print("README.md tables updated from bench/results")


if __name__ == "__main__":
    main()
