#!/usr/bin/env python3
"""Fails when modules of one crate import each other in a circle (issue 22). A module is
a source file; `a` depends on `b` when `a` names a path into `b` (`use crate::b::..`,
`super::b::..`, or such a path inline). A module and the modules inside it are one unit
(a parent declares its children and they may read its items), so only edges between
modules where neither contains the other count. Test modules are left out: a test may
read anything."""
import pathlib
import re
import sys

CRATES = ["cache/src", "engine/src", "stages/src", "report/src", "result-files/src", "src"]
PATH = re.compile(r"\b(crate|super)((?:::\w+)+)")


def modules(src):
    """Module path (tuple) -> file, for every .rs file under src."""
    out = {}
    for f in src.rglob("*.rs"):
        rel = f.relative_to(src).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] in ("mod", "lib", "main"):
            parts = parts[:-1]
        out[tuple(parts)] = f
    return out


def strip_tests(text):
    """The code before the test module, without comment lines (doc links are no imports)."""
    i = text.find("#[cfg(test)]\nmod tests")
    text = text if i < 0 else text[:i]
    return "\n".join(l for l in text.splitlines() if not l.lstrip().startswith("//"))


def resolve(mods, base, segs):
    """The deepest module named by the path `base + segs`."""
    path = list(base)
    best = None
    for s in segs:
        path.append(s)
        if tuple(path) in mods:
            best = tuple(path)
        else:
            break
    return best


def main():
    root = pathlib.Path(__file__).resolve().parent.parent
    bad = []
    for crate in CRATES:
        src = root / crate
        if not src.is_dir():
            continue
        mods = modules(src)
        edges = {m: set() for m in mods}
        for m, f in mods.items():
            text = strip_tests(f.read_text())
            is_dir_mod = f.stem in ("mod", "lib", "main")
            for kind, rest in PATH.findall(text):
                segs = rest.strip(":").split("::")
                if kind == "crate":
                    base = ()
                else:
                    base = list(m if is_dir_mod else m[:-1])
                    while segs and segs[0] == "super":
                        segs = segs[1:]
                        base = base[:-1]
                    base = tuple(base)
                target = resolve(mods, base, segs)
                if target is None or target == m:
                    continue
                # One unit: a module and what it contains.
                if target[: len(m)] == m or m[: len(target)] == target:
                    continue
                edges[m].add(target)
        # Cycles, by depth-first search.
        state = {}
        stack = []

        def visit(m):
            state[m] = 1
            stack.append(m)
            for t in sorted(edges[m]):
                if state.get(t) == 1:
                    cyc = stack[stack.index(t):] + [t]
                    bad.append(crate + ": " + " -> ".join("::".join(c) or "crate" for c in cyc))
                elif t not in state:
                    visit(t)
            stack.pop()
            state[m] = 2

        for m in sorted(mods):
            if m not in state:
                visit(m)
    for b in bad:
        print("circle:", b)
    if bad:
        sys.exit(1)
    print("circles: none among", ", ".join(CRATES))


main()
