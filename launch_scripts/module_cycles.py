#!/usr/bin/env python3
"""Import circles between the modules of the crate (one module per file under src/, src/vendor and src/bin
excluded).

An edge A -> B is any path in A's code (not its comments, strings or `#[cfg(test)]` modules) that names an item of
module B: `use crate::x::y::Z`, `crate::x::y::f(...)`, `super::y::Z`, `$crate::...` in a macro, a `#[macro_export]`
macro by name (`crate::declare_params!` -> the file that defines it), and a path through a module imported by name
(`use crate::bus::validate; ... validate::joint_state(...)`). The target of a path is the longest module prefix
of it.

By default an edge between a module and one of its own ancestors is ignored (a parent module is made of its
children: `cli` running `cli::launch`, and `cli::launch` using `cli::LaunchArgs`, is one module's inside), so
what is reported are circles across the tree: `a::b -> a::c -> a::b`, `x -> y -> x`. `--strict` counts every
edge. Prints each circle (a strongly connected component and one shortest cycle through it) and exits 1 if
there is any (outside the modules given with `--allow PREFIX`, which are printed but tolerated).

    python3 launch_scripts/module_cycles.py [--strict] [--allow model::backbone] [--edges] [SRC_DIR]
"""

import argparse
import os
import re
import sys
from collections import defaultdict, deque


def module_of(rel):
    """`bus/runner/mod.rs` -> `bus::runner`, `bus/msgs.rs` -> `bus::msgs`, `lib.rs` -> `` (the crate)."""
    parts = rel[:-3].split("/")
    if parts[-1] in ("mod", "lib"):
        parts = parts[:-1]
    return "::".join(parts)


def strip_code(text):
    """Removes comments, string and char literals (keeps line structure roughly; enough for path scanning)."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            depth, i = 1, i + 2
            while i < n and depth:
                if text.startswith("/*", i):
                    depth, i = depth + 1, i + 2
                elif text.startswith("*/", i):
                    depth, i = depth - 1, i + 2
                else:
                    i += 1
        elif c == "r" and re.match(r'r#*"', text[i:i + 10]) and not (i and (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'r(#*)"', text[i:])
            end = '"' + m.group(1)
            j = text.find(end, i + len(m.group(0)))
            i = n if j < 0 else j + len(end)
            out.append('""')
        elif c == '"':
            i += 1
            while i < n and text[i] != '"':
                i += 2 if text[i] == "\\" else 1
            i += 1
            out.append('""')
        elif c == "'":
            # a char literal ('x', '\n', '\u{..}') or a lifetime ('a)
            m = re.match(r"'(\\.|\\u\{[0-9a-fA-F]+\}|[^\\'])'", text[i:])
            if m:
                i += len(m.group(0))
                out.append("' '")
            else:
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def strip_test_modules(code):
    """Drops `#[cfg(test)] mod x { ... }` blocks (tests may use anything)."""
    while True:
        m = re.search(r"#\[cfg\(test\)\]\s*(pub(\([^)]*\))?\s+)?mod\s+\w+\s*\{", code)
        if not m:
            return code
        depth, i = 1, m.end()
        while i < len(code) and depth:
            depth += {"{": 1, "}": -1}.get(code[i], 0)
            i += 1
        code = code[: m.start()] + code[i:]


def expand_use(tree):
    """`a::{b::{C, D}, e}` -> [`a::b::C`, `a::b::D`, `a::e`] (aliases `as x` dropped, `self` kept as the module)."""
    tree = re.sub(r"\s+as\s+\w+", "", tree)  # `x as y`: the path is x's
    tree = re.sub(r"\s+", "", tree)

    def split_top(s):
        parts, depth, cur = [], 0, ""
        for ch in s:
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
            else:
                cur += ch
        if cur:
            parts.append(cur)
        return parts

    def go(prefix, s):
        i = s.find("{")
        if i < 0:
            full = prefix + s
            return [full[: -len("::self")] if full.endswith("::self") else full]
        head, body = s[:i], s[i + 1: s.rfind("}")]
        res = []
        for p in split_top(body):
            res.extend(go(prefix + head, p))
        return res

    return go("", tree)


def inline_modules(code):
    """`(start, end, name)` of every inline `mod name { ... }` block."""
    out = []
    for m in re.finditer(r"\bmod\s+(\w+)\s*\{", code):
        depth, i = 1, m.end()
        while i < len(code) and depth:
            depth += {"{": 1, "}": -1}.get(code[i], 0)
            i += 1
        out.append((m.start(), i, m.group(1)))
    return out


def inline_path(blocks, pos):
    """The inline modules enclosing `pos`, outermost first."""
    return [name for (a, b, name) in blocks if a <= pos < b]


def resolve(path, here, modules, inline=()):
    """The module an absolute-or-relative path names (longest module prefix), or None (std, a crate, ...).
    `inline`: the inline modules (`mod os { ... }`) the path is written in, inside file module `here`: `super`
    and `self` count from there (an inline module is part of its file's module)."""
    segs = path.split("::")
    base = (here.split("::") if here else []) + list(inline)
    if segs[0] in ("crate", "$crate"):
        cur, segs = [], segs[1:]
    elif segs[0] == "self":
        cur, segs = list(base)[: len(here.split("::")) if here else 0], segs[1:]
    elif segs[0] == "super":
        cur = list(base)
        while segs and segs[0] == "super":
            cur, segs = cur[:-1], segs[1:]
        # an inline module's parent is its file's module: no deeper than the file
        file_depth = len(here.split("::")) if here else 0
        cur = cur[:file_depth] if len(cur) > file_depth else cur
    elif "::".join(base + [segs[0]]) in modules:
        cur = list(base)  # a child module by its name (`file::Plan` in `cli::launch`)
    else:
        return None
    best = "::".join(cur)
    for s in segs:
        cur = cur + [s]
        name = "::".join(cur)
        if name in modules:
            best = name
        else:
            break
    return best


PATH = re.compile(r"(?<![\w:])((?:\$crate|crate|super|self)(?:::(?:[A-Za-z_]\w*|\{[^;]*?\}))+)")


def scan(src):
    files = {}
    for root, dirs, names in os.walk(src):
        rel_root = os.path.relpath(root, src)
        if rel_root.split(os.sep)[0] in ("vendor", "bin"):
            continue
        for f in names:
            if f.endswith(".rs"):
                rel = os.path.normpath(os.path.join(rel_root, f)).replace(os.sep, "/")
                files[module_of(rel)] = os.path.join(root, f)
    modules = set(files)
    macros = {}
    codes = {}
    for mod, path in files.items():
        raw = open(path, encoding="utf-8").read()
        code = strip_test_modules(strip_code(raw))
        codes[mod] = code
        for m in re.finditer(r"#\[macro_export\]\s*macro_rules!\s*(\w+)", code):
            macros[m.group(1)] = mod
    edges = defaultdict(set)
    for mod, code in codes.items():
        targets = set()
        aliases = {}
        blocks = inline_modules(code)
        for m in re.finditer(r"\buse\s+([^;]+);", code):
            for p in expand_use(m.group(1)):
                t = resolve(p, mod, modules, inline_path(blocks, m.start()))
                if t is None:
                    continue
                last = p.split("::")[-1]
                targets.add(t)
                if last in macros and macros[last] != mod:
                    targets.add(macros[last])
                # a module imported by name: later `name::x` paths go through it
                if p.endswith(last) and t.split("::")[-1:] == [last]:
                    aliases[last] = t
        for m in PATH.finditer(code):
            p = re.sub(r"::\{.*$", "", m.group(1))
            t = resolve(p, mod, modules, inline_path(blocks, m.start()))
            if t is not None:
                targets.add(t)
                last = p.split("::")[-1]
                if last in macros and macros[last] != mod:
                    targets.add(macros[last])
        # a child module by its name (`file::Plan` in `cli::launch`)
        for child in modules:
            parent = child.rsplit("::", 1)[0] if "::" in child else ""
            if child and parent == mod:
                aliases.setdefault(child.split("::")[-1], child)
        for alias, amod in aliases.items():
            for m in re.finditer(r"(?<![\w:])" + re.escape(alias) + r"((?:::[A-Za-z_]\w*)+)", code):
                t = resolve("crate::" + amod + m.group(1), "", modules)
                if t:
                    targets.add(t)
        for m in re.finditer(r"(?<![\w:$])(\w+)!", code):
            if m.group(1) in macros and macros[m.group(1)] != mod and re.search(
                r"\buse\s+[^;]*\b" + m.group(1) + r"\b", code
            ):
                targets.add(macros[m.group(1)])
        targets.discard(mod)
        targets.discard("")  # the crate root only declares modules
        edges[mod] |= targets
    return modules, edges


def related(a, b):
    return a.startswith(b + "::") or b.startswith(a + "::")


def sccs(nodes, edges):
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]
    sys.setrecursionlimit(10000)

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(nodes):
        if v not in index:
            strong(v)
    return out


def shortest_cycle(comp, edges):
    comp = set(comp)
    best = None
    for s in sorted(comp):
        prev = {s: None}
        q = deque([s])
        while q:
            v = q.popleft()
            for w in sorted(edges.get(v, ())):
                if w == s:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    cyc = list(reversed(path)) + [s]
                    if best is None or len(cyc) < len(best):
                        best = cyc
                    q.clear()
                    break
                if w in comp and w not in prev:
                    prev[w] = v
                    q.append(w)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src", nargs="?", default=os.path.join(os.path.dirname(__file__), "..", "src"))
    ap.add_argument("--strict", action="store_true", help="also count edges between a module and its ancestors")
    ap.add_argument("--allow", action="append", default=[], help="tolerate circles inside this module prefix")
    ap.add_argument("--edges", action="store_true", help="print every edge")
    a = ap.parse_args()
    modules, edges = scan(a.src)
    if not a.strict:
        edges = {k: {t for t in v if not related(k, t)} for k, v in edges.items()}
    if a.edges:
        for k in sorted(edges):
            for t in sorted(edges[k]):
                print(f"{k} -> {t}")
    comps = sccs(modules, edges)
    bad = 0
    for c in comps:
        allowed = all(any(m == p or m.startswith(p + "::") for p in a.allow) for m in c)
        cyc = shortest_cycle(c, edges)
        tag = "allowed" if allowed else "CIRCLE"
        print(f"{tag}: {{{', '.join(c)}}}: {' -> '.join(cyc)}")
        bad += not allowed
    n_edges = sum(len(v) for v in edges.values())
    print(f"{len(modules)} modules, {n_edges} edges, {len(comps)} circles ({bad} not allowed)"
          + (" [strict]" if a.strict else ""))
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
