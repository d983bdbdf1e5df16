"""``robotd plan show``: the reactive behaviour plan as text or Graphviz dot (like Fig. 13).

The SBMs (their drives, filters, gains) come from the config; the DBM trees from the
config's starting plan (``[asm] plan``: before learning) or, with ``--tables FILE`` or
``--state-dir D``, from a robot's learned tables (after learning).  This command imports
neither numpy nor OpenCV: only the config, :mod:`robotd.asm.motivation`,
:mod:`robotd.asm.plans` and :mod:`robotd.persist` (which does not either).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from robotd.asm.motivation import DBM, ReactivePlan
from robotd.asm.plans import build_plan
from robotd.config import load_config
from robotd.errors import TableError, UsageError


def _num(value: float) -> str:
    return f"{value:g}"


def _sbm_line(plan: ReactivePlan, index: int) -> str:
    sbm = plan.sbms[index]
    terms = [f"IS {name} x{_num(gain)}" for name, gain in sbm.drive_gains.items()]
    terms += [f"PF {name} x{_num(gain)}" for name, gain in sbm.pf_gains.items()]
    terms += [f"inhibited by {other} x{_num(gain)}" for other, gain in sbm.inhibition.items()]
    terms.append(f"feedback w {_num(sbm.feedback_weight)}")
    return f"SBM {sbm.name}  (goal {sbm.goal}; " + "; ".join(terms) + ")"


def _dbm_line(node: DBM) -> str:
    return (f"{node.pf} -> {node.pattern}  "
            f"[reliability {node.reliability:.3f}, count {node.count}]")


def _tree_lines(dbms: list[DBM], indent: str) -> list[str]:
    if not dbms:
        return [f"{indent}(no DBMs)"]
    lines: list[str] = []
    for root in dbms:
        lines.extend(f"{indent}{'  ' * depth}{_dbm_line(node)}" for depth, node in root.walk())
    return lines


def trees_text(trees: Mapping[str, Any], indent: str = "") -> str:
    """Plain DBM trees (``{sbm: [node, ...]}``) as indented text."""
    lines: list[str] = []
    for name, nodes in trees.items():
        lines.append(f"{indent}SBM {name}")
        lines.extend(_tree_lines([DBM.from_plain(n) for n in nodes], indent + "  "))
    return "\n".join(lines)


def plan_text(plan: ReactivePlan, *, title: str) -> str:
    """The whole plan: every SBM with its Eq. 1 terms, its DBM tree beneath."""
    lines = [f"{title}  (Eq. 2 epsilon {_num(plan.epsilon)}; {plan.dbm_count()} DBMs)"]
    for index, sbm in enumerate(plan.sbms):
        lines.append(_sbm_line(plan, index))
        lines.extend(_tree_lines(sbm.dbms, "  "))
    return "\n".join(lines)


def _quote(text: str) -> str:
    """A dot string literal; a newline in ``text`` becomes dot's centred line break."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'


def plan_dot(plan: ReactivePlan, *, title: str) -> str:
    """The plan as a Graphviz digraph: SBMs (boxes) over their DBM trees (ellipses).

    Inhibition is drawn between the SBMs as dashed edges ending in a bar, from the SBM that
    inhibits to the one inhibited, labelled with the gain ``I_il``.
    """
    lines = ["digraph plan {", f"  label={_quote(title)};", "  labelloc=t;",
             '  node [fontname="Helvetica", fontsize=10];',
             '  edge [fontname="Helvetica", fontsize=9];']
    sbm_ids = {sbm.name: f"sbm{i}" for i, sbm in enumerate(plan.sbms)}
    same_rank = " ".join(sbm_ids.values())
    lines.append(f"  {{ rank=same; {same_rank} }}")
    for i, sbm in enumerate(plan.sbms):
        sid = sbm_ids[sbm.name]
        drives = ", ".join(sbm.drive_gains)
        label = f"SBM {sbm.name}\nIS: {drives}\ngoal: {sbm.goal}"
        lines.append(f"  {sid} [shape=box, style=bold, label={_quote(label)}];")
        for other, gain in sbm.inhibition.items():
            if other in sbm_ids:
                lines.append(f"  {sbm_ids[other]} -> {sid} [style=dashed, arrowhead=tee, "
                             f"constraint=false, label={_quote(_num(gain))}];")
        counter = 0
        stack: list[tuple[str, DBM]] = [(sid, d) for d in reversed(sbm.dbms)]
        while stack:
            parent_id, node = stack.pop()
            nid = f"dbm{i}_{counter}"
            counter += 1
            label = f"{node.pf}\n-> {node.pattern}\nr {node.reliability:.2f}, n {node.count}"
            lines.append(f"  {nid} [shape=ellipse, label={_quote(label)}];")
            lines.append(f"  {parent_id} -> {nid};")
            stack.extend((nid, c) for c in reversed(node.children))
        if not sbm.dbms:
            lines.append(f"  {sid}_none [shape=plaintext, label=\"(no DBMs)\"];")
            lines.append(f"  {sid} -> {sid}_none [style=dotted, arrowhead=none];")
    lines.append("}")
    return "\n".join(lines)


def _learned_trees(args: argparse.Namespace) -> tuple[Mapping[str, Any], str] | None:
    """The learned trees of ``--tables`` or ``--state-dir``, and where they came from."""
    from robotd.persist import TableStore, read_file

    if args.tables is not None and args.state_dir is not None:
        raise UsageError("give --tables FILE or --state-dir D, not both")
    if args.tables is not None:
        path = Path(args.tables)
        if not path.is_file():
            raise UsageError(f"{path}: no such tables file")
        return read_file(path).tables.plan, str(path)
    if args.state_dir is not None:
        store = TableStore(args.state_dir)
        if not store.main_path.exists() and not store.prev_path.exists():
            raise UsageError(f"{args.state_dir}: no learned tables there yet "
                             f"({store.main_path.name}); without --state-dir the starting "
                             "plan of the config is shown")
        file, _, backup = store.read_current()
        source = file.source + (" (the previous generation)" if backup else "")
        return file.tables.plan, source
    return None


def cmd_plan_show(args: argparse.Namespace) -> int:
    """``robotd plan show [--dot] [--state-dir D | --tables FILE] [--config F]``."""
    config = load_config(args.config)
    plan = build_plan(config.asm.plan, config.asm)
    learned = _learned_trees(args)
    if learned is None:
        title = f"plan {config.asm.plan!r} (before learning, from the config)"
    else:
        trees, source = learned
        unknown = sorted(set(trees) - {s.name for s in plan.sbms})
        if unknown:
            raise TableError(f"{source}: DBM trees for SBMs this config does not have: "
                             f"{', '.join(unknown)}")
        try:
            plan.load_trees(trees)
        except (TypeError, ValueError) as exc:
            raise TableError(f"{source}: a DBM tree cannot be read: {exc}") from None
        title = f"plan learned ({source})"
        # A robot loading these tables keeps the config's tree where they have none: say so.
        missing = [s.name for s in plan.sbms if s.name not in trees]
        if missing:
            title += f"; {', '.join(missing)} from the config (not in the tables)"
    print(plan_dot(plan, title=title) if args.dot else plan_text(plan, title=title))
    return 0
