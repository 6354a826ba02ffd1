#!/usr/bin/env python3
"""Module-level import graph of each crate of the workspace, and its import cycles.

Reads every module a crate declares (`mod x;` from `lib.rs` down, `x.rs` or `x/mod.rs`), and
the `use` statements in it: `use crate::...`, `use super::...`, `use self::...` and paths that
start at a child module. An import of an item that a module only re-exports (`pub use`) counts
as an import of the module that defines it, so `use crate::Gate` depends on `gate`, not on the
crate root. Test code (`#[cfg(test)]` modules, inline or in their own files) is left out
unless `--tests`. Qualified paths in code (`super::one_sample::LARGE_MIN_QUBITS`) count as
imports too, unless `--use-only`.

Prints, per crate, the cycles among modules (files) and among folders (a crate's top-level
modules: `fused::sweep` belongs to `fused`), each with the `use` lines that close it, and the
imports that run up a layer: each crate's top-level modules are declared in `LAYERS`, lowest
first, and a module may import only those below it (a top-level module missing from `LAYERS`
is reported too). Exits 1 when there is any. Run from the repository root:

    python3 scripts/import_graph.py            # every crate
    python3 scripts/import_graph.py circuits   # one crate, by folder
"""

import argparse
import re
import sys
from pathlib import Path

CRATES = {"qsac": "src", "qsac-autodiff": "autodiff/src", "qsac-circuits": "circuits/src",
          "qsac-python": "python/src"}

# Each crate's top-level modules, lowest layer first: a module imports only modules listed
# before it. qsac-circuits' order is the one docs/circuits.md draws.
LAYERS = {
    "qsac": ["input", "integrity", "plot", "models", "rl", "tensorboard", "experiments", "cli"],
    "qsac-autodiff": ["scalar", "alloc", "simd", "parallelism", "state", "tensor", "value",
                      "tape", "gradcheck", "ops", "params", "nn", "optim"],
    "qsac-circuits": ["ir", "kernels", "io", "grad", "engines", "tape", "evaluate"],
    "qsac-python": ["arrays", "circuit", "env", "benchmark"],
}


def strip_comments(text):
    """Drops `//` and `/* */` comments and the contents of string and char literals, keeping
    line breaks, so braces and `use` inside them are not read as code."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif c == "r" and re.match(r'r#*"', text[i:i + 8]) and (i == 0 or not text[i - 1].isalnum()):
            hashes = re.match(r'r(#*)"', text[i:]).group(1)
            end = text.find('"' + hashes, i + 2 + len(hashes))
            end = n if end < 0 else end + 1 + len(hashes)
            out.append('""' + "\n" * text.count("\n", i, end))
            i = end
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j + 1
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:i + 4]):
            m = re.match(r"'(\\.|[^\\'])'", text[i:i + 4])
            out.append("' '")
            i += len(m.group(0))
        else:
            out.append(c)
            i += 1
    return "".join(out)


def expand_use_tree(tree):
    """`a::{b, c::{d, e as f}, self}` -> [[a, b], [a, c, d], [a, c, e], [a]]."""
    tree = re.sub(r"\s+", "", tree)

    def parse(s, i):
        prefix, paths = [], []
        while i < len(s):
            m = re.match(r"[A-Za-z_][A-Za-z0-9_]*|\*", s[i:])
            if s[i] == "{":
                i += 1
                while True:
                    sub, i = parse(s, i)
                    paths += [prefix if p == ["self"] else prefix + p for p in sub]
                    if s[i] == ",":
                        i += 1
                    if i < len(s) and s[i] == "}":
                        return paths, i + 1
            elif m:
                word = m.group(0)
                i += len(word)
                if s.startswith("as", i) and not s.startswith("::", i):
                    i = re.match(r"as[A-Za-z0-9_]+", s[i:]).end() + i
                if word == "self" and prefix:
                    return [prefix], i
                prefix = prefix + [word]
                if s.startswith("::", i):
                    i += 2
                    continue
                return [prefix], i
            else:
                return ([prefix] if prefix else []), i
        return ([prefix] if prefix else []), i

    paths, _ = parse(tree, 0)
    return paths


class Module:
    def __init__(self, path, file, is_test):
        self.path = path  # tuple of segments below the crate root
        self.file = file
        self.is_test = is_test
        self.children = {}  # name -> module path
        self.uses = []  # (segments as written, line, scope, is_test, is_reexport)


MOD_DECL = re.compile(r"^\s*((?:#\[[^\]]*\]\s*)*)(?:pub(?:\([^)]*\))?\s+)?mod\s+([A-Za-z_][A-Za-z0-9_]*)\s*([;{])")
QUALIFIED = re.compile(r"(?<![A-Za-z0-9_:])((?:crate|super|self)(?:::[A-Za-z_][A-Za-z0-9_]*)+)")
USE_LINE = re.compile(r"^\s*(?:#\[[^\]]*\]\s*)*(pub(?:\([^)]*\))?\s+)?use\s+")


def load_crate(root_dir):
    root_dir = Path(root_dir)
    root_file = root_dir / "lib.rs"
    if not root_file.exists():
        root_file = root_dir / "main.rs"
    modules = {}

    def visit(path, file, is_test):
        mod = Module(path, file, is_test)
        modules[path] = mod
        code = strip_comments(file.read_text())
        child_dir = file.parent if file.name in ("mod.rs", "lib.rs", "main.rs") else file.with_suffix("")
        # Inline modules: a stack of (name, brace depth at which it closes, is_test).
        scope, depth, pending_cfg_test = [], 0, False
        lines = code.split("\n")
        stmt, stmt_line, stmt_scope, stmt_test, stmt_pub = None, 0, (), False, False
        mod.line_scope = {}
        mod.use_lines = set()
        for lineno, line in enumerate(lines, 1):
            in_test = is_test or any(t for _, _, t in scope)
            mod.line_scope[lineno] = (tuple(s for s, _, _ in scope), in_test)
            if stmt is None:
                if re.search(r"#\[cfg\(test\)\]", line):
                    pending_cfg_test = True
                m = MOD_DECL.match(line)
                if m:
                    test = pending_cfg_test or "cfg(test)" in m.group(1)
                    pending_cfg_test = False
                    name = m.group(2)
                    if m.group(3) == ";" and not scope:
                        for cand in (child_dir / f"{name}.rs", child_dir / name / "mod.rs"):
                            if cand.exists():
                                mod.children[name] = path + (name,)
                                visit(path + (name,), cand, in_test or test)
                                break
                    elif m.group(3) == "{":
                        scope.append((name, depth + 1, in_test or test))
                elif line.strip() and not line.strip().startswith("#"):
                    pending_cfg_test = False
                u = USE_LINE.match(line)
                if u:
                    stmt, stmt_line = line[u.end():], lineno
                    stmt_scope = tuple(s for s, _, _ in scope)
                    stmt_test, stmt_pub = in_test, bool(u.group(1))
            else:
                stmt += " " + line
            if stmt is not None and ";" in stmt:
                mod.use_lines.update(range(stmt_line, lineno + 1))
                tree = stmt.split(";", 1)[0]
                for seg in expand_use_tree(tree):
                    mod.uses.append((seg, stmt_line, stmt_scope, stmt_test, stmt_pub and not stmt_scope))
                stmt = None
            depth += line.count("{") - line.count("}")
            while scope and depth < scope[-1][1]:
                scope.pop()
        mod.code = code

    visit((), root_file, False)
    return modules


def resolve(modules, here, inline, segs):
    """Absolute segments of a `use` path written in module `here` (inside inline modules
    `inline`), or None for another crate's path."""
    if not segs:
        return None
    base = list(here) + list(inline)
    head = segs[0]
    if head == "crate":
        return list(segs[1:])
    if head in ("super", "self"):
        cur = base
        rest = list(segs)
        while rest and rest[0] in ("super", "self"):
            if rest[0] == "super":
                cur = cur[:-1]
            rest = rest[1:]
        return cur + rest
    # A path relative to this module: one of its child modules (or inline modules).
    if not inline and head in modules[tuple(here)].children:
        return list(here) + list(segs)
    return None


def module_of(modules, segs, seen=None):
    """The module that defines what absolute path `segs` names, following re-exports."""
    seen = seen or set()
    i = 0
    cur = ()
    while i < len(segs) and cur + (segs[i],) in modules:
        cur = cur + (segs[i],)
        i += 1
    item = segs[i] if i < len(segs) else None
    if item is None or item == "*" or (cur, item) in seen:
        return cur
    seen.add((cur, item))
    for seg, _, scope, _, is_reexport in modules[cur].uses:
        if is_reexport and seg and seg[-1] == item and not scope:
            target = resolve(modules, cur, (), seg)
            if target is not None:
                return module_of(modules, target, seen)
    return cur


def graph(modules, tests, use_only):
    """Edges `from -> to` between modules, each with the lines that make it."""
    edges = {}
    for path, mod in modules.items():
        if mod.is_test and not tests:
            continue
        # A re-export (`pub use` at the top of a module) is a path to the item's own module,
        # followed by `module_of`, not a dependency of the module that re-exports it, unless
        # that module's own code uses the name too.
        def used_here(name):
            pattern = re.compile(r"\b" + re.escape(name) + r"\b")
            return any(pattern.search(line) for i, line in enumerate(mod.code.split("\n"), 1)
                       if i not in mod.use_lines and not MOD_DECL.match(line)
                       and (tests or not mod.line_scope[i][1]))
        uses = [(s, l, sc, t) for s, l, sc, t, reexport in mod.uses
                if not reexport or (s and used_here(s[-1]))]
        if not use_only:
            for lineno, line in enumerate(mod.code.split("\n"), 1):
                if lineno in mod.use_lines:
                    continue
                scope, in_test = mod.line_scope[lineno]
                for m in QUALIFIED.finditer(line):
                    uses.append((m.group(1).split("::"), lineno, scope, in_test))
        for segs, lineno, scope, is_test in uses:
            if is_test and not tests:
                continue
            target = resolve(modules, path, scope, segs)
            if target is None:
                continue
            to = module_of(modules, target)
            if to == path or (to not in modules):
                continue
            if modules[to].is_test and not tests:
                continue
            edges.setdefault((path, to), []).append(f"{mod.file}:{lineno}: {'::'.join(segs)}")
    return edges


def cycles(nodes, edges):
    """Strongly connected components of more than one node (Tarjan), each with one cycle
    through all of it when the component is a simple ring, else a shortest cycle per node."""
    adj = {n: sorted({b for (a, b) in edges if a == n}) for n in nodes}
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in adj[v]:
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

    for n in sorted(nodes):
        if n not in index:
            strong(n)
    return out, adj


def shortest_cycle(start, comp, adj):
    """A shortest path start -> ... -> start inside `comp` (breadth first)."""
    comp = set(comp)
    prev, frontier = {start: None}, [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in adj[v]:
                if w == start:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    return list(reversed(path)) + [start]
                if w in comp and w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return None


def name(path):
    return "::".join(path) if path else "(crate root)"


def report(crate, modules, edges, level, show_lines):
    if level == "folder":
        fold = lambda p: p[:1]
        nodes = {fold(p) for p in modules}
        folded = {}
        for (a, b), lines in edges.items():
            if fold(a) != fold(b) and fold(a) and fold(b):
                folded.setdefault((fold(a), fold(b)), []).extend(lines)
        edges = folded
    else:
        nodes = set(modules)
    comps, adj = cycles(nodes, edges)
    print(f"{crate}: {len(comps)} {level}-level import cycle(s) among {len(nodes)} {level}s, "
          f"{len(edges)} edges")
    done = set()
    for comp in comps:
        print(f"  cycle over {len(comp)}: {', '.join(name(c) for c in comp)}")
        for start in comp:
            ring = shortest_cycle(start, comp, adj)
            key = frozenset(zip(ring, ring[1:]))
            if key in done:
                continue
            done.add(key)
            print("    " + " -> ".join(name(c) for c in ring))
            if show_lines:
                for a, b in zip(ring, ring[1:]):
                    for line in edges[(a, b)][:3]:
                        print(f"      {name(a)} -> {name(b)}  {line}")
    return len(comps)


def layer_violations(crate, modules, edges, show_lines):
    """Imports between top-level modules that run up (or across to an unlisted) layer, and
    top-level non-test modules missing from `LAYERS`; prints each and returns how many."""
    order = LAYERS.get(crate, [])
    rank = {m: i for i, m in enumerate(order)}
    tops = sorted({p[0] for p, m in modules.items() if len(p) == 1 and not m.is_test})
    bad = 0
    for t in tops:
        if t not in rank:
            print(f"  {t}: not in LAYERS[{crate!r}] (give it a layer)")
            bad += 1
    ups = {}
    for (a, b), lines in edges.items():
        if a[:1] != b[:1] and a and b and a[0] in rank and b[0] in rank and rank[b[0]] > rank[a[0]]:
            ups.setdefault((a[0], b[0]), []).extend(lines)
    for (a, b), lines in sorted(ups.items()):
        print(f"  up a layer: {a} -> {b}")
        if show_lines:
            for line in lines[:3]:
                print(f"      {line}")
    bad += len(ups)
    print(f"{crate}: {len(ups)} import(s) up a layer ({' < '.join(order)})")
    return bad


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("crates", nargs="*", help="crate folders (src, autodiff, circuits, python)")
    ap.add_argument("--tests", action="store_true", help="count test modules' imports too")
    ap.add_argument("--use-only", action="store_true",
                    help="count `use` lines only, not qualified paths in code (`super::a::B`)")
    ap.add_argument("--lines", action="store_true", help="print the imports that close each cycle")
    args = ap.parse_args()
    total = 0
    for crate, src in CRATES.items():
        if args.crates and not any(src == c or src.startswith(c.rstrip("/") + "/") for c in args.crates):
            continue
        if not Path(src).exists():
            continue
        modules = load_crate(src)
        edges = graph(modules, args.tests, args.use_only)
        for level in ("module", "folder"):
            total += report(crate, modules, edges, level, args.lines)
        total += layer_violations(crate, modules, edges, args.lines)
    sys.exit(1 if total else 0)


if __name__ == "__main__":
    main()
