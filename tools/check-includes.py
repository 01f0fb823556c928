#!/usr/bin/env python3
"""The layer rule of docs/architecture.md, checked on every #include of the library.

A file of layer L (src/L/ or include/lever/L/; include/lever/*.hpp and src/common/ are
`common`) may include the headers of L and of the layers before it in the table of
docs/architecture.md's "Layers" section, never those after it, and a private header only from
its own folder. src/python and tools/ are front ends: they may include every layer.
Within the layers of MODULE_LAYERS, the modules (a header include/lever/L/X.hpp with its
src/L/X.cpp) include each other without a cycle: no module calls back into one that calls it.
Prints one line per violation, FILE:LINE: what, and exits 1 if there is any.

Usage: tools/check-includes.py [ROOT]   (default: the repository holding this script)
"""
import pathlib
import re
import sys

INCLUDE = re.compile(r'^\s*#\s*include\s*"([^"]+)"')
FRONT_ENDS = {"python", "tools"}
# The layers whose modules are checked for cycles. Not yet app (the commands share cli.hpp with
# cli_fit, which dispatches to them) and model (rocket.cpp prints rocket_fingerprint's value).
MODULE_LAYERS = {"estimation"}


def layer_order(architecture: pathlib.Path) -> list[str]:
    """The first column of the table under '## Layers', in order."""
    layers, in_section = [], False
    for line in architecture.read_text(encoding="utf-8").splitlines():
        if line.startswith("## "):
            in_section = line.strip() == "## Layers"
            continue
        m = re.match(r"^\|\s*([a-z_]+)\s*\|", line)
        if in_section and m and m.group(1) != "layer":
            layers.append(m.group(1))
    return layers


def layer_of_header(name: str, layers: list[str]) -> str | None:
    """lever/errors.hpp -> common, lever/io/detail/x.hpp -> io; None for a non-library header."""
    parts = name.split("/")
    if parts[0] != "lever":
        return None
    if len(parts) == 2:
        return "common"
    return parts[1] if parts[1] in layers else "?" + parts[1]


def file_layer(rel: pathlib.PurePosixPath) -> str | None:
    if rel.parts[0] == "tools":
        return "tools"
    if rel.parts[0] == "src" and len(rel.parts) > 2:
        return rel.parts[1]
    if rel.parts[:2] == ("include", "lever"):
        return rel.parts[2] if len(rel.parts) > 3 else "common"
    return None


def violations(root: pathlib.Path) -> list[str]:
    layers = layer_order(root / "docs" / "architecture.md")
    if not layers:
        return [f"{root / 'docs/architecture.md'}: no layer table under '## Layers'"]
    rank = {name: i for i, name in enumerate(layers)}
    found = []
    files = [p for d in ("src", "include", "tools") for p in sorted((root / d).rglob("*"))
             if p.suffix in (".cpp", ".hpp", ".h")]
    for path in files:
        rel = pathlib.PurePosixPath(path.relative_to(root).as_posix())
        mine = file_layer(rel)
        if mine is None:
            continue
        if mine not in rank and mine not in FRONT_ENDS:
            found.append(f"{rel}:1: folder '{mine}' is no layer of docs/architecture.md")
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            m = INCLUDE.match(line)
            if not m:
                continue
            name = m.group(1)
            theirs = layer_of_header(name, layers)
            if theirs is None:
                # A private header: only one of the same folder (or src/<layer>/ of the header's own layer).
                if "/" in name or not (path.parent / name).exists():
                    found.append(f"{rel}:{number}: private header \"{name}\" is not in {rel.parent}/")
                continue
            if theirs.startswith("?"):
                found.append(f"{rel}:{number}: \"{name}\" is in no layer of docs/architecture.md")
            elif mine not in FRONT_ENDS and rank[theirs] > rank[mine]:
                found.append(f"{rel}:{number}: {mine} includes \"{name}\" of the later layer {theirs}")
    return found + module_cycles(root, files)


def module_of(rel: pathlib.PurePosixPath) -> tuple[str, str] | None:
    """(layer, stem) of a layer's public header or source file; None elsewhere."""
    if rel.parts[0] == "src" and len(rel.parts) == 3 and rel.parts[1] in MODULE_LAYERS:
        return rel.parts[1], rel.stem
    if rel.parts[:2] == ("include", "lever") and len(rel.parts) == 4 and rel.parts[2] in MODULE_LAYERS:
        return rel.parts[2], rel.stem
    return None


def module_cycles(root: pathlib.Path, files: list[pathlib.Path]) -> list[str]:
    """One line per cycle among a layer's modules, naming the includes that close it."""
    edges: dict[tuple[str, str], dict[tuple[str, str], str]] = {}
    for path in files:
        rel = pathlib.PurePosixPath(path.relative_to(root).as_posix())
        mine = module_of(rel)
        if mine is None:
            continue
        edges.setdefault(mine, {})
        for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            m = INCLUDE.match(line)
            parts = m.group(1).split("/") if m else []
            if len(parts) == 3 and parts[0] == "lever" and parts[1] == mine[0]:
                theirs = (parts[1], pathlib.PurePosixPath(parts[2]).stem)
                if theirs != mine:
                    edges[mine].setdefault(theirs, f"{rel}:{number}")
    found, state, stack = [], {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(edges.get(node, {})):
            if state.get(nxt) == "open":
                cycle = stack[stack.index(nxt):] + [nxt]
                where = ", ".join(edges[a][b] for a, b in zip(cycle, cycle[1:]))
                names = " -> ".join(n[1] for n in cycle)
                found.append(f"{where.split(',')[0]}: {node[0]} modules include each other in a cycle: {names} ({where})")
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node)
    return found


def main() -> int:
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).resolve().parent.parent)
    found = violations(root)
    for v in found:
        print(v)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
