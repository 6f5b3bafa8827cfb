"""Regenerates the parameter reference from the parameter tree (one source of truth).

    python tools/param_docs.py          # rewrite docs/PARAMETERS.md between the markers
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lifefish_addon.core.params import GROUPS, param_table  # noqa: E402

BEGIN, END = "<!-- params:begin -->", "<!-- params:end -->"
PAGE = ROOT / "docs" / "PARAMETERS.md"


def table() -> str:
    """Markdown: one section per group, a row per parameter."""
    out = []
    for group, cls in GROUPS.items():
        out += [f"**{group}**: {cls.__doc__.splitlines()[0]}", "",
                "| parameter | default | range | unit | what it does |",
                "|---|---:|---|---|---|"]
        for g, name, default, meta in param_table():
            if g != group:
                continue
            if meta.get("matrix"):
                rng, dflt = "rows sum to 1", "4x4"
            else:
                rng, dflt = f"{meta['lo']:g} .. {meta['hi']:g}", f"{default:g}"
            out.append(f"| `{group}.{name}` | {dflt} | {rng} | {meta['unit']} | "
                       f"{meta['doc']} |")
        out.append("")
    return "\n".join(out)


def main() -> int:
    text = PAGE.read_text(encoding="utf-8")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    PAGE.write_text(f"{head}{BEGIN}\n{table()}\n{END}{tail}", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
