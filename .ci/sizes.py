#!/usr/bin/env python3
"""Fails when a Rust source file of the workspace is over 1,200 lines or a function in
it over 150 (issue 22: code the next engineer can read in one sitting). A function's
length runs from its `fn` line to the line of its closing brace, found by counting
braces outside strings, chars and comments; test modules count like any other code."""
import pathlib
import re
import sys

MAX_FILE, MAX_FN = 1200, 150
FN = re.compile(r"^\s*(pub(\([a-z]+\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+(\w+)")


def code_only(line, state):
    """The line with string/char literals and comments blanked; `state` carries an open
    block comment or raw string across lines."""
    out, i, n = [], 0, len(line)
    while i < n:
        if state["block"]:
            j = line.find("*/", i)
            if j < 0:
                return "".join(out)
            state["block"], i = False, j + 2
            continue
        if state["raw"]:
            j = line.find('"' + "#" * state["raw_hashes"], i)
            if j < 0:
                return "".join(out)
            i, state["raw"] = j + 1 + state["raw_hashes"], False
            continue
        if state["str"]:
            while i < n and line[i] != '"':
                i += 2 if line[i] == "\\" else 1
            if i < n:
                state["str"] = False
                i += 1
            continue
        c = line[i]
        if line.startswith("//", i):
            break
        if line.startswith("/*", i):
            state["block"], i = True, i + 2
            continue
        m = re.match(r'r(#*)"', line[i:])
        if m and (i == 0 or not (line[i - 1].isalnum() or line[i - 1] == "_")):
            state["raw"], state["raw_hashes"], i = True, len(m.group(1)), i + len(m.group(0))
            continue
        if c == '"':
            state["str"], i = True, i + 1
            continue
        if c == "'":
            m = re.match(r"'(\\.|\\u\{[0-9a-fA-F]+\}|[^\\'])'", line[i:])
            if m:
                i += len(m.group(0))
                continue
        out.append(c)
        i += 1
    return "".join(out)


def main():
    root = pathlib.Path(__file__).resolve().parent.parent
    bad = []
    for path in sorted(root.rglob("*.rs")):
        rel = path.relative_to(root)
        if rel.parts[0] in ("target",) or "target" in rel.parts:
            continue
        lines = path.read_text().splitlines()
        if len(lines) > MAX_FILE:
            bad.append(f"{rel}: {len(lines)} lines (at most {MAX_FILE})")
        state = {"block": False, "raw": False, "raw_hashes": 0, "str": False}
        stack = []  # (name, start line, depth at which its body opened)
        depth = 0
        pending = None
        for no, line in enumerate(lines, 1):
            m = FN.match(line)
            if m and not state["block"] and not state["str"] and not state["raw"]:
                pending = (m.group(6), no)
            code = code_only(line, state)
            for ch in code:
                if ch == "{":
                    depth += 1
                    if pending:
                        stack.append((pending[0], pending[1], depth))
                        pending = None
                elif ch == "}":
                    if stack and stack[-1][2] == depth:
                        name, start, _ = stack.pop()
                        if no - start + 1 > MAX_FN:
                            bad.append(f"{rel}:{start}: fn {name} is {no - start + 1} lines (at most {MAX_FN})")
                    depth -= 1
                elif ch == ";" and pending:
                    pending = None  # a declaration without a body
    for b in bad:
        print(b)
    if bad:
        sys.exit(1)
    print("sizes: every file within", MAX_FILE, "lines, every function within", MAX_FN)


main()
