"""The floors of the tree (docs/architecture.md): a module imports only the floors below its own,
or its own group; the companion process never loads the simulator.

Every import in every module counts, the ones inside functions too (they run just the same).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("longline", "companion", "sitl_plant", "mission")

#: (prefix, floor, group), most specific prefix first. Same floor, other group: forbidden too.
FLOORS = (
    ("longline.base", 0, "foundation"),
    ("companion.node", 3, "companion-node"),
    ("companion", 1, "companion-core"),
    ("sitl_plant.server", 3, "plant-server"),
    ("sitl_plant", 1, "plant-core"),
    ("mission", 2, "mission"),
    ("longline.records", 2.5, "records"),
    ("longline.sim", 3, "simulator"),
    ("longline.tools", 4, "tools"),
    ("longline.cli", 5, "cli"),
    ("longline.__main__", 5, "cli"),
    ("longline", 0, "foundation"),  # the package itself: its __init__ imports nothing
)


def floor_of(module: str) -> tuple[float, str]:
    for prefix, floor, group in FLOORS:
        if module == prefix or module.startswith(prefix + "."):
            return floor, group
    raise AssertionError(f"{module} is on no floor: add it to FLOORS and docs/architecture.md")


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported module) for every import of a project package in the file."""
    tree = ast.parse(path.read_text(), str(path))
    me = module_name(path)
    out = []
    typing_only = {id(n) for blk in ast.walk(tree) if isinstance(blk, ast.If) and _is_type_checking(blk.test)
                   for stmt in blk.body for n in ast.walk(stmt)}
    for node in ast.walk(tree):
        if id(node) in typing_only:  # `if TYPE_CHECKING:` imports never run
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this package
                base = me.split(".")[: len(me.split(".")) - node.level + (1 if path.name == "__init__.py" else 0)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # `from pkg import sub` imports the submodule pkg.sub when there is one
            names = []
            for a in node.names:
                sub = f"{mod}.{a.name}"
                names.append(sub if _is_module(sub) else mod)
        else:
            continue
        out += [(node.lineno, n) for n in names if n.split(".")[0] in PACKAGES]
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _is_module(name: str) -> bool:
    p = ROOT.joinpath(*name.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def sources() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def test_every_module_is_on_a_floor():
    for p in sources():
        floor_of(module_name(p))


def test_no_module_imports_a_higher_floor_or_a_sibling_group():
    bad = []
    for p in sources():
        me = module_name(p)
        f_me, g_me = floor_of(me)
        for line, target in project_imports(p):
            f_t, g_t = floor_of(target)
            if g_t == g_me:
                continue
            if f_t >= f_me:
                bad.append(f"{p.relative_to(ROOT)}:{line}: {me} ({g_me}, floor {f_me}) imports {target} "
                           f"({g_t}, floor {f_t})")
    assert not bad, "imports against the floors:\n" + "\n".join(bad)


def test_no_import_cycles_between_modules():
    graph = {module_name(p): {t for _, t in project_imports(p)} for p in sources()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if t == m or t not in graph:
                continue
            if state.get(t) == 1:
                return stack[stack.index(t):] + [t]
            if state.get(t) is None:
                cyc = visit(t)
                if cyc:
                    return cyc
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if state.get(m) is None:
            cyc = visit(m)
            assert cyc is None, "import cycle: " + " -> ".join(cyc)


#: the plant's parameter *declarations* (pydantic blocks a mission file carries: vehicle, autopilot,
#: plant) are all the companion may load of sitl_plant: a mission names the truth it is flown
#: against, and the companion validates the whole file. No model, no server, no simulator.
COMPANION_MAY_LOAD = {"sitl_plant", "sitl_plant.params"}


@pytest.mark.parametrize("entry", ["companion.node.main", "companion.node.flight", "companion.node.bus",
                                   "companion.node.mavlink_link"])
def test_the_companion_process_never_loads_the_simulator(entry):
    """What starting the companion imports, measured in a fresh interpreter."""
    code = (f"import sys, {entry}\nALLOWED = {sorted(COMPANION_MAY_LOAD)!r}\n"
            "bad = sorted(m for m in sys.modules if m.startswith(('sitl_plant', 'longline.sim', 'longline.tools')) and m not in ALLOWED)\n"
            "print(' '.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"importing {entry} loads: {out.stdout.strip()}"


def test_every_module_imports():
    """Each module imports (in a fresh interpreter): an attribute a split left behind (a module
    asking another for a name it no longer defines) fails here, not first in a process or image."""
    names = sorted(m for m in map(module_name, sources()) if not m.endswith("__main__"))
    code = ("import importlib, sys, traceback\nbad = []\n"
            f"for name in {names!r}:\n"
            "    try:\n        importlib.import_module(name)\n"
            "    except Exception:\n        bad.append(name + ': ' + traceback.format_exc(limit=2).strip().splitlines()[-1])\n"
            "print('\\n'.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == "", f"modules that do not import:\n{out.stdout}"
