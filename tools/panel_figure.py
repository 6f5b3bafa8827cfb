"""Draws what the LifeFish sidebar tab holds, from the real definitions, in Blender's style.

    python tools/panel_figure.py                        # writes docs/img/panel.png
    python tools/panel_figure.py --out out/panel.png --preset p4 --list

Blender's window cannot be captured where the docs are built, so this reads what the
panel is made of instead of a screenshot: the panels, their rows and their order from
``lifefish_addon/blender/ui.py``, the fields' names and defaults from
``lifefish_addon/blender/props.py`` and the operators' labels from ``ops.py`` (all three
parsed with ``ast``: nothing of them is imported, so no bpy is needed), and every
parameter group and field from the one parameter table, ``lifefish_addon.core.params``.
Every group panel is drawn open (Blender opens them on a click). Both branches of a
condition in a ``draw`` are shown (the fish is an armature, a custom frame range is
set); labels made at draw time from the scene are left out.
"""

from __future__ import annotations

import argparse
import ast
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lifefish_addon.core.params import GROUPS, MODULES, load_preset, param_table  # noqa: E402
from lifefish_addon.core.world import SimConfig  # noqa: E402

BLENDER = ROOT / "lifefish_addon" / "blender"
ITEMS = ("prop", "operator", "menu")
# Blender's default dark theme, roughly: region, panel header, fields, text.
BG, HEADER, FIELD, BUTTON, EMPTY, TEXT, DIM = ("#303030", "#3d3d3d", "#545454", "#595959",
                                               "#1d1d1d", "#e6e6e6", "#a0a0a0")
ROW_H, COL_W = 22, 360


@dataclass
class Row:
    """One line of a panel: items side by side, each (kind, label, value)."""

    items: list[tuple[str, str, str]]


@dataclass
class Panel:
    title: str
    parent: str = ""
    group: str = ""  # the parameter group a group panel shows
    toggle: bool = False  # a checkbox in the header (the fish's Enabled)
    rows: list[Row] = field(default_factory=list)


def _tree(name: str) -> ast.Module:
    return ast.parse((BLENDER / name).read_text(encoding="utf-8"), name)


def _literals(tree: ast.Module) -> dict:
    """The module-level names bound to plain literals (tuples, dicts, strings ...)."""
    out = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and \
                isinstance(node.targets[0], ast.Name):
            try:
                out[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    return out


def _value(node: ast.AST, env: dict):
    """A default written as a small expression (literals, names in ``env``, attributes,
    arithmetic, round); None where it is anything else. Nothing is executed."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name):
        return env.get(node.id)
    if isinstance(node, ast.Attribute):
        base = _value(node.value, env)
        return getattr(base, node.attr, None) if base is not None else None
    if isinstance(node, ast.BinOp):
        a, b = _value(node.left, env), _value(node.right, env)
        ops = {ast.Add: float.__add__, ast.Sub: float.__sub__, ast.Mult: float.__mul__,
               ast.Div: float.__truediv__}
        if a is None or b is None or type(node.op) not in ops:
            return None
        return ops[type(node.op)](float(a), float(b))
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
            node.func.id == "round" and len(node.args) == 1:
        v = _value(node.args[0], env)
        return round(v) if v is not None else None
    return None


def properties() -> dict[str, dict[str, tuple[str, str, object]]]:
    """Class name -> field -> (kind, label, default) of props.py's property groups."""
    tree = _tree("props.py")
    env = {**_literals(tree), "SimConfig": SimConfig}
    out = {}
    for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
        fields_ = {}
        for node in cls.body:
            if not (isinstance(node, ast.AnnAssign) and isinstance(node.annotation, ast.Call)):
                continue
            call = node.annotation
            kw = {k.arg: k.value for k in call.keywords}
            if "name" not in kw:
                continue
            kind = getattr(call.func, "id", "")
            default = _value(kw["default"], env) if "default" in kw else None
            if kind == "EnumProperty" and "items" in kw:
                items = _value(kw["items"], env)
                if items is None and not isinstance(kw["items"], ast.Name):
                    items = ast.literal_eval(kw["items"])
                default = dict((k, n) for k, n, *_ in items or ()).get(default, default)
            fields_[node.target.id] = (kind, ast.literal_eval(kw["name"]), default)
        out[cls.name] = fields_
    return out


def operator_labels() -> dict[str, str]:
    """bl_idname -> bl_label of every operator in ops.py."""
    out = {}
    for cls in (n for n in _tree("ops.py").body if isinstance(n, ast.ClassDef)):
        attrs = {t.id: ast.literal_eval(s.value) for s in cls.body
                 if isinstance(s, ast.Assign) for t in s.targets
                 if isinstance(t, ast.Name) and t.id in ("bl_idname", "bl_label")}
        if "bl_idname" in attrs:
            out[attrs["bl_idname"]] = attrs.get("bl_label", attrs["bl_idname"])
    return out


def _statements(body: list[ast.stmt]):
    """The statements of a draw method in source order, both branches of each if."""
    for st in body:
        if isinstance(st, ast.If):
            yield from _statements(st.body)
            yield from _statements(st.orelse)
        elif isinstance(st, (ast.For, ast.With)):
            yield from _statements(st.body)
        else:
            yield st


def _text(call: ast.Call) -> str | None:
    for k in call.keywords:
        if k.arg == "text" and isinstance(k.value, ast.Constant):
            return k.value.value
    return None


def _item(call: ast.Call, props: dict, ops: dict) -> tuple[str, str, str] | None:
    """(kind, label, value) of one layout call; ``props`` the fields of the property
    group that the call's first argument is."""
    kind, text = call.func.attr, _text(call)
    args = [a.value for a in call.args if isinstance(a, ast.Constant)]
    icon = next((k.value.value for k in call.keywords if k.arg == "icon"
                 and isinstance(k.value, ast.Constant)), "")
    if text == "" and kind == "operator":  # an icon button
        return "icon", {"ADD": "+", "REMOVE": "-"}.get(icon, "o"), ""
    if kind == "prop" and args:
        pkind, label, default = props.get(args[0], ("", args[0], None))
        kind = {"BoolProperty": "check", "PointerProperty": "pointer",
                "EnumProperty": "enum", "StringProperty": "text"}.get(pkind, "number")
        if isinstance(default, float):
            default = f"{default:g}"
        return kind, label if text is None else text, "" if default is None else str(default)
    if kind == "operator" and args:
        return "button", ops.get(args[0], args[0]) if text is None else text, ""
    if kind == "menu":
        return "enum", "", text or "Preset"
    return None


def _owner(arg: ast.AST, names: dict[str, str], props: dict) -> dict:
    """The fields of the property group a ``prop`` call reads: the scene's where its
    first argument comes from ``scene`` (``st = scene.lifefish``), else the fish's."""
    text = ast.unparse(arg)
    while text in names:
        text = names[text]
    return props.get("LIFEFISH_PG_scene" if "scene" in text else "LIFEFISH_PG_fish", {})


def _draw_rows(fn: ast.FunctionDef, props: dict, ops: dict) -> list[Row]:
    """The rows a draw method makes: the items on one ``layout.row()`` share a line."""
    rows, row_vars, last, names = [], set(), None, {}
    for st in _statements(fn.body):
        if isinstance(st, ast.Assign) and len(st.targets) == 1 and \
                isinstance(st.targets[0], ast.Name):
            names[st.targets[0].id] = ast.unparse(st.value)
        if isinstance(st, ast.Assign) and isinstance(st.value, ast.Call) and \
                getattr(st.value.func, "attr", "") == "row":
            row_vars |= {t.id for t in st.targets if isinstance(t, ast.Name)}
            last = None
            continue
        calls = [c for c in ast.walk(st) if isinstance(c, ast.Call)
                 and isinstance(c.func, ast.Attribute) and c.func.attr in ITEMS]
        for call in sorted(calls, key=lambda c: c.col_offset):
            owner = _owner(call.args[0], names, props) if call.args else {}
            item = _item(call, owner, ops)
            if item is None:
                continue
            recv = getattr(call.func.value, "id", None)
            if recv in row_vars and recv == last and rows:
                rows[-1].items.append(item)
            else:
                rows.append(Row([item]))
            last = recv
    return rows


def layout(preset: str = "sapphire_devil") -> list[Panel]:
    """Every panel of the tab in order: ui.py's own panels, then one per parameter group
    (ui.PANEL_ORDER: the paper's groups, then the rest of params.GROUPS)."""
    tree = _tree("ui.py")
    props, ops = properties(), operator_labels()
    panels = []
    for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
        if not any(getattr(b, "id", "") == "Panel" for b in cls.bases):
            continue
        attrs = {t.id: s.value for s in cls.body if isinstance(s, ast.Assign)
                 for t in s.targets if isinstance(t, ast.Name)}
        methods = {f.name: f for f in cls.body if isinstance(f, ast.FunctionDef)}
        panel = Panel(ast.literal_eval(attrs["bl_label"]),
                      ast.literal_eval(attrs["bl_parent_id"]) if "bl_parent_id" in attrs
                      else "", toggle="draw_header" in methods)
        if "draw" in methods:
            panel.rows = _draw_rows(methods["draw"], props, ops)
            for row in panel.rows:
                row.items = [("enum", "", preset) if k == "enum" and not lab and v == "Preset"
                             else (k, lab, v) for k, lab, v in row.items]
        panels.append(panel)
    return panels + group_panels(tree, preset)


def group_panels(tree: ast.Module, preset: str) -> list[Panel]:
    """The parameter panels, with the values ``preset`` sets (its name, or '' for the
    table's defaults)."""
    ui, labels = _literals(tree), _literals(_tree("props.py")).get("GROUP_LABELS", {})
    order = tuple(ui["PAPER_ORDER"]) + tuple(g for g in GROUPS if g not in ui["PAPER_ORDER"])
    values = load_preset(preset).to_dict() if preset else {}
    panels = []
    for group in order:
        title = "Cruise" if group == "cruise" else labels.get(
            group, group.replace("_", " ").title())
        panel = Panel(title, "Fish", group=group)
        if group == "cruise":
            panel.rows = [Row([("note", ui["CRUISE_TEXT"], "")])]
        for g, name, default, meta in param_table():
            if g != group:
                continue
            value = values.get(group, {}).get(name, default)
            if meta.get("matrix"):
                panel.rows.append(Row([("matrix", meta["label"], value)]))
                continue
            label = f"{meta['label']} ({meta['unit']})" if meta.get("unit") else meta["label"]
            panel.rows.append(Row([("number", label, f"{value:.4g}")]))
        panels.append(panel)
    return panels


def _note(text: str) -> list[str]:
    """A note's lines as the panel wraps them."""
    return textwrap.wrap(text, 58)


def _height(panel: Panel) -> int:
    """Rows a panel takes: header, rows (a matrix takes six, a note a row per line), gap."""
    rows = sum(6 if r.items[0][0] == "matrix" else len(_note(r.items[0][1]))
               if r.items[0][0] == "note" else 1 for r in panel.rows)
    return rows + 2


def columns(panels: list[Panel], n: int) -> list[list[Panel]]:
    """Panels packed in order into ``n`` columns of about equal height."""
    total = sum(_height(p) for p in panels)
    cols, cur, used = [], [], 0
    for p in panels:
        if cur and used + _height(p) / 2 > total / n * (len(cols) + 1) and len(cols) < n - 1:
            cols.append(cur)
            cur = []
        cur.append(p)
        used += _height(p)
    return cols + [cur]


def _box(ax, x, y, w, h, color, radius=4.0):
    from matplotlib.patches import FancyBboxPatch

    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle=f"round,pad=0,rounding_size={radius}",
                                linewidth=0, facecolor=color))


def _draw_item(ax, kind, label, value, x, y, w):
    """One item at (x, y) top left, ``w`` wide, in the property-split style."""
    mid, fy, fh = y + ROW_H / 2, y + 3, ROW_H - 6
    if kind == "icon":
        _box(ax, x, fy, w, fh, BUTTON, 2)
        ax.text(x + w / 2, mid, label, color=TEXT, ha="center", va="center", fontsize=9)
        return
    if kind == "button":
        _box(ax, x, fy, w, fh, BUTTON)
        ax.text(x + w / 2, mid, label, color=TEXT, ha="center", va="center", fontsize=8)
        return
    if kind == "enum" and not label:  # the preset menu: a field across the row
        _box(ax, x, fy, w, fh, FIELD)
        ax.text(x + 8, mid, value, color=TEXT, va="center", fontsize=8)
        ax.text(x + w - 8, mid, "v", color=DIM, ha="right", va="center", fontsize=7)
        return
    split = x + 0.5 * w
    ax.text(split - 8, mid, label, color=DIM, ha="right", va="center", fontsize=7.5)
    if kind == "check":  # ticked where its default is True, as Blender draws it
        ticked = value == "True"
        _box(ax, split, fy + 1, fh - 2, fh - 2, "#4772b3" if ticked else FIELD, 2)
        if ticked:
            ax.text(split + (fh - 2) / 2, mid, "v", color=TEXT, ha="center", va="center",
                    fontsize=7)
        return
    _box(ax, split, fy, x + w - split, fh, EMPTY if kind in ("pointer", "text") else FIELD)
    ax.text(split + 8, mid, value, color=TEXT, va="center", fontsize=8)
    if kind == "enum":
        ax.text(x + w - 8, mid, "v", color=DIM, ha="right", va="center", fontsize=7)


def _draw_matrix(ax, label, value, x, y, w) -> float:
    """A transition matrix as ui.py draws it: a box, a header row, one row per module."""
    _box(ax, x, y + 2, w, 6 * ROW_H - 4, "#383838")
    ax.text(x + 8, y + ROW_H / 2, label, color=TEXT, va="center", fontsize=7.5)
    cw = (w - 16) / 5
    heads = ["from \\ to", *(m[:5].title() for m in MODULES)]
    for i, line in enumerate([heads, *([m.title(), *(f"{v:.2f}" for v in row)]
                                       for m, row in zip(MODULES, value))]):
        yy = y + (i + 1) * ROW_H
        for j, cell in enumerate(line):
            cx = x + 8 + j * cw
            if i and j:
                _box(ax, cx + 1, yy + 3, cw - 2, ROW_H - 6, FIELD, 2)
            ax.text(cx + (cw / 2 if i and j else 2), yy + ROW_H / 2, cell, color=TEXT,
                    ha="center" if i and j else "left", va="center", fontsize=7)
    return 6 * ROW_H


def _draw_panel(ax, panel: Panel, x: float, y: float) -> float:
    """A panel at (x, y) top left; returns the height used."""
    w = COL_W - 24
    _box(ax, x, y, w, ROW_H + 2, HEADER)
    indent = 12 if panel.parent else 0
    ax.text(x + 10 + indent, y + ROW_H / 2 + 1, "v", color=DIM, va="center", fontsize=7)
    tx = x + 24 + indent
    if panel.toggle:
        _box(ax, tx, y + 5, ROW_H - 8, ROW_H - 8, FIELD, 2)
        ax.text(tx + (ROW_H - 8) / 2, y + ROW_H / 2 + 1, "x", color=TEXT, ha="center",
                va="center", fontsize=7)
        tx += ROW_H
    ax.text(tx, y + ROW_H / 2 + 1, panel.title, color=TEXT, va="center", fontsize=8.5,
            weight="bold")
    yy = y + ROW_H + 6
    for row in panel.rows:
        kind, label, value = row.items[0]
        if kind == "matrix":
            yy += _draw_matrix(ax, label, value, x + 6, yy, w - 12)
            continue
        if kind == "note":
            for line in _note(label):
                ax.text(x + 10, yy + ROW_H / 2, line, color=DIM, va="center", fontsize=7)
                yy += ROW_H
            continue
        icons = sum(k == "icon" for k, _l, _v in row.items)
        iw = (w - 12 - icons * ROW_H) / max(len(row.items) - icons, 1)
        xx = x + 6
        for k, lab, val in row.items:
            step = ROW_H if k == "icon" else iw
            _draw_item(ax, k, lab, val, xx, yy, step - (2 if len(row.items) > 1 else 0))
            xx += step
        yy += ROW_H
    return yy - y + ROW_H


def draw(panels: list[Panel], out: Path, n_columns: int = 3) -> Path:
    """The panels in ``n_columns`` side by side, and the sidebar's tab, into a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = columns(panels, n_columns)
    height = max(sum(_height(p) for p in c) for c in cols) * ROW_H + 40
    width = n_columns * COL_W + 30
    fig = plt.figure(figsize=(width / 100, height / 100), dpi=100, facecolor=BG)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.axis("off")
    for i, col in enumerate(cols):
        y = 12.0
        for panel in col:
            y += _draw_panel(ax, panel, 12 + i * COL_W, y)
    _box(ax, width - 24, 8, 20, 80, HEADER, 3)
    ax.text(width - 14, 48, "LifeFish", color=TEXT, rotation=-90, ha="center",
            va="center", fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, facecolor=BG)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "panel.png")
    ap.add_argument("--preset", default="sapphire_devil",
                    help="the preset whose values the fish panels show ('' for the "
                         "parameter table's defaults)")
    ap.add_argument("--list", action="store_true", help="also print the panels and fields")
    a = ap.parse_args(argv)
    panels = layout(a.preset)
    if a.list:
        for p in panels:
            print(f"{p.title}: " + "; ".join(lab or val for r in p.rows
                                              for _k, lab, val in r.items))
    print(f"wrote {draw(panels, a.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
