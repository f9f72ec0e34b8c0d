"""The layout is the architecture: layers import downwards only, and no module cycle exists."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'herding_ros'
#: Each layer may import only the layers after it in this list.
LAYERS = ['nodes', 'study', 'sim', 'control', 'core']


def _module(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Every herding_ros module and the herding_ros modules it imports (anywhere in it)."""
    modules = {_module(p, root): p for p in root.rglob('*.py')}
    graph = {}
    for name, path in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom) and node.module:
                targets = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            edges |= {t for t in targets if t in modules and t != name}
        graph[name] = edges
    return graph


def _layer(module: str) -> str | None:
    parts = module.split('.')
    return parts[1] if len(parts) > 2 and parts[1] in LAYERS else None


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as a path, or None (depth-first search)."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m):
        state[m] = 1
        path.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return path[path.index(n) :] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 30  # the walk saw the whole package
    cycle = find_cycle(graph)
    assert cycle is None, ' -> '.join(cycle)


def test_layers_import_downwards_only():
    bad = []
    for module, edges in import_graph().items():
        mine = _layer(module)
        for target in edges:
            theirs = _layer(target)
            if mine and theirs and LAYERS.index(theirs) < LAYERS.index(mine):
                bad.append(f'{module} -> {target}')
            if target == 'herding_ros' and module != 'herding_ros':
                bad.append(f'{module} imports the package root')
    assert not bad, bad


def test_the_checker_finds_a_planted_cycle(tmp_path):
    """The cycle test can fail: two modules importing each other (one lazily) are reported."""
    pkg = tmp_path / 'herding_ros'
    (pkg / 'core').mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'core' / '__init__.py').write_text('')
    (pkg / 'core' / 'a.py').write_text('from herding_ros.core import b\n')
    (pkg / 'core' / 'b.py').write_text('def f():\n    from herding_ros.core.a import x\n')
    cycle = find_cycle(import_graph(pkg))
    assert cycle is not None and set(cycle) == {'herding_ros.core.a', 'herding_ros.core.b'}


def test_every_controller_kind_is_registered_once_and_runs():
    """Adding a kind touches the registry: the study, herding_sim and the node list it."""
    import numpy as np

    from herding_ros.control.registry import KINDS, ControlSpec, make_policy
    from herding_ros.study.montecarlo import build_parser

    sheep, dogs = np.array([[1.0, 0.1], [1.2, -0.2]]), np.array([[-1.0, 0.5]])
    for name in KINDS:
        spec = ControlSpec(controller=name, dog_max_speed=1.0)
        out = make_policy(spec, sheep, dogs)(sheep, dogs)
        assert out.u.shape == (1, 2) and np.isfinite(out.u).all(), name
        assert np.linalg.norm(out.u) <= 1.0 + 1e-6 or name == 'paper', name
    args = build_parser().parse_args(['--controller', ','.join(KINDS)])
    assert args.controller == list(KINDS)
