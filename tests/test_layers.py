"""The layer order of the package: no module imports from a higher floor or from a sibling room of its own floor
(function-level imports included), so the rule of README.md's layout holds without a tool."""

from __future__ import annotations

import ast
from pathlib import Path

SOURCE = Path(__file__).resolve().parents[1] / "src"

#: The floors, ground first; each holds rooms (a module, or a package with everything under it).
FLOORS = [
    ["selfcal._compat", "selfcal._version", "selfcal.units", "selfcal.plain", "selfcal.records", "selfcal.parallel"],
    ["selfcal.errors"],
    ["selfcal.geometry", "selfcal.camera", "selfcal.noise"],
    ["selfcal.session", "selfcal.fit_report"],
    ["selfcal.motions", "selfcal.result"],
    ["selfcal.solvers.engine"],
    ["selfcal.solvers.judge"],
    ["selfcal.solvers.options"],
    ["selfcal.solvers.linear"],
    ["selfcal.solvers.refined"],
    ["selfcal.solvers.__init__", "selfcal.io"],
    ["selfcal.report", "selfcal.planning", "selfcal.exports", "selfcal.sim"],
    ["selfcal.vision"],
    ["selfcal.lab"],
    ["selfcal.__init__"],
    ["selfcal.cli"],
    ["selfcal.__main__"],
]


def room_of(module: str) -> str:
    """The room a module stands in: a package's own ``__init__`` when FLOORS names it, else the longest room that
    is the module or holds it."""
    rooms = [room for floor in FLOORS for room in floor]
    if f"{module}.__init__" in rooms:
        return f"{module}.__init__"
    holding = [room for room in rooms if module == room or module.startswith(room + ".")]
    assert holding, f"{module} stands in no room of FLOORS: add it"
    return max(holding, key=len)


def floor_of(room: str) -> int:
    return next(i for i, floor in enumerate(FLOORS) if room in floor)


def modules() -> dict[str, Path]:
    out = {}
    for path in (SOURCE / "selfcal").rglob("*.py"):
        parts = list(path.relative_to(SOURCE).with_suffix("").parts)
        out[".".join(parts[:-1]) if parts[-1] == "__init__" else ".".join(parts)] = path
    return out


def imports(path: Path, package: str) -> set[str]:
    """The selfcal modules a file imports (absolute or relative, at any depth of the code)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("selfcal")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            if base.startswith("selfcal"):
                found.add(base)
    return found


def test_no_module_imports_from_a_higher_floor_or_a_sibling_room():
    known = modules()
    wrong = []
    for module, path in known.items():
        own = room_of(module)
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for target in imports(path, package):
            if target not in known:
                continue  # a name imported from a package's __init__ is checked against that package
            other = room_of(target)
            if other != own and floor_of(other) >= floor_of(own):
                wrong.append(f"{module} (floor {floor_of(own)}) imports {target} (floor {floor_of(other)})")
    assert wrong == []


def test_the_rule_sees_an_upward_import():
    assert floor_of(room_of("selfcal.cli.solve")) > floor_of(room_of("selfcal.solvers.refined.pipeline"))
    assert room_of("selfcal.solvers") == "selfcal.solvers.__init__" and room_of("selfcal") == "selfcal.__init__"
    assert floor_of(room_of("selfcal.solvers.engine.model")) < floor_of(room_of("selfcal.solvers.refined.fit"))
