"""The package's layers: imports (inside functions too) point one way, with no cycle, and each
extension point's registry is complete."""

from __future__ import annotations

import ast

import pytest

from .conftest import REPO

PACKAGE = REPO / "smc_pin"
#: lower first; a module may import its own layer and the layers below it
LAYERS = ["base", "dynamics", "control", "sim", "setup", "viz", "output", "apps", "package"]
BASE = {"smc_pin.errors", "smc_pin.files", "smc_pin.registry"}


def _modules() -> dict[str, ast.Module]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(REPO).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = ast.parse(path.read_text(encoding="utf-8"))
    return out


def _layer(module: str) -> str:
    if module in BASE:
        return "base"
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in LAYERS) else "package"


def _imports(name: str, tree: ast.Module, modules: dict[str, ast.Module]) -> set[str]:
    """The package's modules ``name`` imports, anywhere in it (functions and TYPE_CHECKING too)."""
    found = set()
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{name}: relative import"
            targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for t in targets:
            while t and t not in modules:
                t = t.rpartition(".")[0]
            if t.startswith("smc_pin") and t != name:
                found.add(t)
    return found


def test_no_import_points_up_a_layer():
    modules = _modules()
    bad = []
    for name, tree in modules.items():
        here = LAYERS.index(_layer(name))
        for target in _imports(name, tree, modules):
            if target == "smc_pin" and name != "smc_pin.__main__":
                # `from smc_pin import __version__`: the package's own constant
                continue
            if LAYERS.index(_layer(target)) > here:
                bad.append(f"{name} ({_layer(name)}) imports {target} ({_layer(target)})")
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    modules = _modules()
    graph = {
        m: {t for t in _imports(m, tree, modules) if not m.startswith(t + ".")}
        for m, tree in modules.items()
    }
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in graph[m]:
            if state.get(t) == 1:
                pytest.fail("import cycle: " + " -> ".join([*path[path.index(t) :], t]))
            if t not in state:
                visit(t, [*path, t])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [m])


def test_the_control_layer_knows_nothing_of_configs_or_files():
    modules = _modules()
    for name, tree in modules.items():
        if _layer(name) in ("dynamics", "control"):
            imported = {
                a.name.split(".")[0]
                for node in ast.walk(tree)
                if isinstance(node, ast.Import | ast.ImportFrom)
                for a in (node.names if isinstance(node, ast.Import) else [node])
                if isinstance(a, ast.alias)
            }
            froms = {
                node.module.split(".")[0]
                for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.module
            }
            assert not ({"yaml", "pydantic"} & (imported | froms)), name


def test_every_registered_name_has_its_settings():
    from smc_pin.control import CONTROLLERS, IDENTIFIERS
    from smc_pin.setup.control import CONTROLLER_SETTINGS, IDENTIFIER_SETTINGS
    from smc_pin.setup.plants import PLANT_SETTINGS
    from smc_pin.sim.plants import PLANTS

    assert {CONTROLLERS[n] for n in CONTROLLERS} == set(CONTROLLER_SETTINGS)
    assert {IDENTIFIERS[n] for n in IDENTIFIERS} == set(IDENTIFIER_SETTINGS)
    assert set(PLANTS) == set(PLANT_SETTINGS)


def test_the_schema_takes_its_names_from_the_registries():
    from smc_pin.control import CONTROLLERS
    from smc_pin.control.base import Controller
    from smc_pin.setup.loading import parse_config

    @CONTROLLERS.register("test_only_controller")
    class _Extra(Controller):  # a registered name is accepted without any other edit
        def reset(self, eta0=None):  # pragma: no cover
            pass

        def step(self, q, dq, y_r, dy_r, ddy_r, dt, m_p=0.0, d=None):  # pragma: no cover
            return q

    try:
        data = {
            "robot": {"urdf": "two_link", "payload_frame": "tip"},
            "reference": {"q": [0, 0]},
            "controller": {"type": "test_only_controller"},
        }
        assert parse_config(data).controller.type == "test_only_controller"
    finally:
        CONTROLLERS._entries.pop("test_only_controller")
    with pytest.raises(Exception, match="unknown controller 'test_only_controller'"):
        parse_config(data)
