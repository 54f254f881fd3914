#!/usr/bin/env python3
"""Lists the dependency cycles between the modules (files) of src/.

Each file is a module (`src/cpu/assign.rs` is `cpu::assign`, `src/cpu/mod.rs` is `cpu`). A
module depends on another when it names a path into it: `crate::a::b::item` in a `use`
tree or in code, `super::item`, or `child::item` for a child module declared with `mod`. A
path is resolved to the longest module it starts with. Declaring a child (`mod child;`), the
crate root's re-exports (`crate::Error`) and unit tests (from `#[cfg(test)]` to the end of a
file) are not dependencies.

    python3 scripts/module-cycles.py          # prints the cycles; exit 1 if there is one
    python3 scripts/module-cycles.py --edges  # also prints every dependency
    python3 scripts/module-cycles.py --top    # the same for top-level modules (`cpu::*` as one)
"""

import pathlib
import re
import sys

SRC = pathlib.Path(__file__).resolve().parent.parent / "src"


def module_of(path):
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] in ("mod", "lib", "main"):
        parts.pop()
    return tuple(parts)


def strip_comments(text):
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    # String literals (WGSL sources, messages) hold no paths.
    return re.sub(r'"(\\.|[^"\\])*"', '""', text)


def use_paths(tree):
    """The paths of a use tree `a::{b, c::{d, e}}`, as lists of segments."""
    tree = re.sub(r"\s+as\s+\w+", "", tree)
    tree = re.sub(r"\s+", "", tree)

    def parse(s, i, prefix, out):
        seg = ""
        while i < len(s):
            c = s[i]
            if c == "{":
                i += 1
                while True:
                    i = parse(s, i, prefix + [x for x in seg.split("::") if x], out)
                    if s[i] == ",":
                        i += 1
                        if s[i] == "}":
                            break
                        continue
                    break
                i += 1  # '}'
                seg = None
                return i
            if c in ",}":
                break
            seg += c
            i += 1
        if seg is not None:
            out.append(prefix + [x for x in seg.split("::") if x])
        return i

    out = []
    parse(tree, 0, [], out)
    return out


def main():
    files = {module_of(p): p for p in SRC.rglob("*.rs")}
    modules = set(files)
    edges = {}
    for module, path in files.items():
        text = strip_comments(path.read_text())
        # A module's unit tests (at its end) are not part of the layering.
        text = text.split("#[cfg(test)]")[0]
        children = set(re.findall(r"^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+(\w+)\s*;", text, re.M))
        paths = []
        for tree in re.findall(r"\buse\s+([^;]+);", text):
            paths += use_paths(tree)
        paths += [p.split("::") for p in re.findall(r"\b(?:crate|super|self)(?:::\w+)+", text)]
        paths += [
            p.split("::")
            for p in re.findall(r"(?<![:\w])(\w+(?:::\w+)+)", text)
            if p.split("::")[0] in children
        ]
        deps = set()
        for segs in paths:
            if not segs:
                continue
            if segs[0] == "crate":
                absolute = segs[1:]
            elif segs[0] == "super":
                base = list(module)
                while segs and segs[0] == "super":
                    base = base[:-1]
                    segs = segs[1:]
                absolute = base + segs
            elif segs[0] == "self":
                absolute = list(module) + segs[1:]
            elif segs[0] in children:
                absolute = list(module) + segs
            else:
                continue
            target = max(
                (tuple(absolute[:k]) for k in range(len(absolute) + 1) if tuple(absolute[:k]) in modules),
                key=len,
            )
            if target and target != module and target != ():
                deps.add(target)
        edges[module] = deps

    if "--top" in sys.argv:
        top = {}
        for m, deps in edges.items():
            top.setdefault(m[:1], set()).update(d[:1] for d in deps if d[:1] != m[:1])
        edges = top

    name = lambda m: "::".join(m) or "crate"
    if "--edges" in sys.argv:
        for m in sorted(edges):
            print(f"{name(m)} -> {', '.join(sorted(name(d) for d in edges[m]))}")

    # Tarjan's strongly connected components.
    index, low, stack, on, sccs = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            scc = []
            while True:
                w = stack.pop()
                on.discard(w)
                scc.append(w)
                if w == v:
                    break
            if len(scc) > 1:
                sccs.append(scc)

    sys.setrecursionlimit(10000)
    for v in sorted(edges):
        if v not in index:
            visit(v)
    for scc in sccs:
        members = set(scc)
        print("cycle:", " <-> ".join(sorted(name(m) for m in scc)))
        for m in sorted(scc):
            inside = sorted(name(d) for d in edges[m] if d in members)
            print(f"    {name(m)} uses {', '.join(inside)}")
    if sccs:
        sys.exit(1)
    print(f"no cycle among {len(edges)} modules")


if __name__ == "__main__":
    main()
