"""The architecture's layers, checked over the whole import graph of the real modules (the imports inside
functions too): a module imports only from its own layer or those below, and the simulator and the AIIP
never import each other. A test that feeds the checker an upward import shows that it fails."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAYERS: tuple[tuple[str, ...], ...] = (
    ("bbcs",),                                        # the blackboard: key space, models, codec, client, store
    ("geometry",),                                    # cameras, geodesy, ground, landmarks, outlines
    ("aiip_core",),                                   # pure image processing
    ("service_layer",),                               # what every service does
    ("aiip_services", "uav_agents"),                  # image services; the simulator (never each other)
    ("ground_segment",),                              # station, consumers, dashboard, reports
    ("evaluation",),                                  # offline drivers for tests and benchmarks
)
APART = {"aiip_services": "uav_agents", "uav_agents": "aiip_services"}
"""Packages of one layer that meet only on the blackboard."""
NOT_IN_CORE = ("zenoh", "bbcs.board", "bbcs.store", "bbcs.router", "service_layer")
"""What the image-processing core never imports: it does no I/O."""


def owner(module: str) -> str | None:
    """The most specific layer entry (package) a module belongs to, or None (a third-party module)."""
    matches = [p for layer in LAYERS for p in layer if module == p or module.startswith(p + ".")]
    return max(matches, key=len) if matches else None


def level(package: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if package in layer)


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """{module: the modules it imports}, for every module of the project's packages under ``root``."""
    graph = {}
    for top in {p.split(".")[0] for layer in LAYERS for p in layer}:
        for path in sorted((root / top).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            package = module if parts[-1] == "__init__" else module.rpartition(".")[0]
            imported = set()
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    imported.update(alias.name for alias in node.names)
                elif isinstance(node, ast.ImportFrom):
                    base = node.module or ""
                    if node.level:                                   # relative: from .core import x
                        anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                        base = ".".join(anchor + ([base] if base else []))
                    imported.update(f"{base}.{alias.name}" if owner(f"{base}.{alias.name}") else base
                                    for alias in node.names)
            graph[module] = imported
    return graph


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Every import that goes up a layer, across packages that must stay apart, or out of the pure core."""
    found = []
    for module, imported in sorted(graph.items()):
        mine = owner(module)
        if mine is None:
            continue
        for target in sorted(imported):
            theirs = owner(target)
            if mine == "aiip_core" and any(target == x or target.startswith(x + ".") for x in NOT_IN_CORE):
                found.append(f"{module} imports {target}: the image-processing core does no I/O")
            if theirs is None:
                continue
            if level(theirs) > level(mine):
                found.append(f"{module} imports {target}: {theirs} is above {mine}")
            elif APART.get(mine.split(".")[0]) == theirs.split(".")[0]:
                found.append(f"{module} imports {target}: {mine.split('.')[0]} and {theirs.split('.')[0]} meet "
                             "only on the blackboard")
    return found


def test_no_module_imports_upwards():
    graph = import_graph()
    assert len(graph) > 100 and "ground_segment.dashboard.live" in graph       # every module was read
    assert violations(graph) == []


def test_an_upward_import_is_caught(tmp_path):
    for package, source in (("bbcs", "from geometry.geodesy import LocalFrame\n"),
                            ("geometry", ""),
                            ("aiip_services", "def f():\n    from uav_agents import world\n"),
                            ("aiip_core", "import zenoh\nfrom aiip_services.cli import app\n"),
                            ("uav_agents", ""), ("ground_segment", ""), ("service_layer", ""), ("evaluation", "")):
        folder = tmp_path / package
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "__init__.py").write_text("")
        (folder / "sneaky.py").write_text(source)
    assert violations(import_graph(tmp_path)) == [
        "aiip_core.sneaky imports aiip_services.cli.app: aiip_services is above aiip_core",
        "aiip_core.sneaky imports zenoh: the image-processing core does no I/O",
        "aiip_services.sneaky imports uav_agents.world: aiip_services and uav_agents meet only on the blackboard",
        "bbcs.sneaky imports geometry.geodesy.LocalFrame: geometry is above bbcs",
    ]
