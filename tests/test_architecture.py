"""The code's shape: one package per pipeline stage, imports one way only, modest sizes.

The stages, in the order the data flows (each may import only those before it):

    dmc_dart -> repro.core -> repro.recording -> repro.jobs -> repro.learning -> repro.runs
             -> repro.skill -> repro.study -> repro.present -> repro.bench -> repro.cli

and, narrower than that order, the packages each one may import (`ALLOWED`).

Read with `ast`, not by importing, so a violation is found even in code no test runs.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = [
    "dmc_dart",
    "repro.core",
    "repro.recording",
    "repro.jobs",
    "repro.learning",
    "repro.runs",
    "repro.skill",
    "repro.study",
    "repro.present",
    "repro.bench",
    "repro.cli",
]
ALLOWED: dict[str, set[str]] = {
    "dmc_dart": set(),
    "repro.core": {"dmc_dart"},  # the config checks the domain's variant names
    "repro.recording": {"repro.core"},  # the MCAP format only
    "repro.jobs": {"repro.core"},  # runs jobs, knows nothing of what they compute
    "repro.learning": {"dmc_dart", "repro.core"},
    "repro.runs": {"dmc_dart", "repro.core", "repro.learning", "repro.recording"},
    "repro.skill": {"dmc_dart", "repro.core", "repro.learning", "repro.recording"},
    "repro.study": {
        "dmc_dart",
        "repro.core",
        "repro.jobs",
        "repro.learning",
        "repro.recording",
        "repro.runs",
        "repro.skill",
    },
    "repro.present": {
        "dmc_dart",
        "repro.core",
        "repro.jobs",
        "repro.learning",
        "repro.recording",
        "repro.runs",
        "repro.skill",
        "repro.study",
    },
    "repro.bench": set(LAYERS) - {"repro.bench", "repro.cli"},  # it measures them all
    "repro.cli": set(LAYERS) - {"repro.cli"},
}
"""The packages each package may import (besides itself and the package root ``repro``, which
holds only ``__version__``)."""
STAGES = [p for p in LAYERS if p.startswith("repro.") and p != "repro.cli"]
MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 80
KNOWN_LARGE: dict[str, int] = {}
"""Exceptions to the limits, by ``path`` or ``path::function``: none left (the modules and
functions over them when the layout was introduced have been split by concern). An entry may only
ever shrink; nothing new may join."""


def _modules() -> dict[str, Path]:
    out = {}
    for base in ("repro", "dmc_dart"):
        for p in sorted((ROOT / base).rglob("*.py")):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


MODULES = _modules()


def _layer(module: str) -> int:
    if module == "repro":  # the package root holds only __version__
        return 1
    for i in reversed(range(len(LAYERS))):
        if module == LAYERS[i] or module.startswith(LAYERS[i] + "."):
            return i
    raise AssertionError(f"{module} belongs to no stage: put it in one of {LAYERS}")


def _resolve(name: str) -> str | None:
    """The project module an imported name refers to (None: not ours)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


@functools.cache
def _tree(path: Path) -> ast.Module:
    """The parsed file, once per session (the tests only read the trees)."""
    return ast.parse(path.read_text())


@functools.cache
def _imports(path: Path) -> list[tuple[str, int, bool]]:
    """(imported project module, line, at module level) of every import in a file; an import
    inside a function counts as at module level when its line says ``# lazy: <why>`` (a project
    module that pulls in a heavy third-party package, imported only on the path that needs it)."""
    return list(_each_import(path))


def _each_import(path: Path):
    lines = path.read_text().splitlines()
    tree = _tree(path)
    top = set(map(id, tree.body))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            target = _resolve(name)
            if target is not None:
                lazy = "# lazy:" in lines[node.lineno - 1]
                yield target, node.lineno, id(node) in top or lazy


def test_every_module_belongs_to_a_stage():
    for module in MODULES:
        _layer(module)


def test_imports_point_down_the_pipeline_only():
    up = []
    for module, path in MODULES.items():
        for target, line, _ in _imports(path):
            if _layer(target) > _layer(module):
                up.append(f"{path.relative_to(ROOT)}:{line} imports {target} (a later stage)")
    assert not up, "\n".join(up)


def _package(module: str) -> str:
    return next(p for p in reversed(LAYERS) if module == p or module.startswith(p + "."))


def test_allowed_dependencies_name_every_package():
    assert set(ALLOWED) == set(LAYERS)


def test_each_package_imports_only_what_it_may():
    bad = []
    for module, path in MODULES.items():
        if module == "repro":
            continue
        me = _package(module)
        for target, line, _ in _imports(path):
            if target == "repro":
                continue
            other = _package(target)
            if other != me and other not in ALLOWED[me]:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target} ({me} may not)")
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    graph = {m: {t for t, _, _ in _imports(p) if t != m} for m, p in MODULES.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycle = stack[stack.index(t) :] + [t]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_project_modules_are_imported_at_module_level_outside_the_cli():
    local = [
        f"{path.relative_to(ROOT)}:{line} imports {target} inside a function"
        for module, path in MODULES.items()
        if _layer(module) != LAYERS.index("repro.cli")  # the CLI package: every module of it
        for target, line, at_top in _imports(path)
        if not at_top
    ]
    assert not local, "\n".join(local)


def test_modules_and_functions_stay_small():
    big = []
    for path in MODULES.values():
        rel = str(path.relative_to(ROOT))
        text = path.read_text()
        n = text.count("\n")
        if n > KNOWN_LARGE.get(rel, MAX_MODULE_LINES):
            big.append(f"{rel}: {n} lines")
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > KNOWN_LARGE.get(f"{rel}::{node.name}", MAX_FUNCTION_LINES):
                    big.append(f"{rel}:{node.lineno} {node.name}: {length} lines")
    assert not big, "\n".join(big)


MAX_PARAMETERS = 9
"""At most this many parameters a function (``self`` and ``cls`` aside): options travel as one
object (`repro.study.options.StudyOptions`, `repro.recording.creps.CrepsBatch`). Click commands
(a function of `repro.cli` with decorators: one parameter per option) and the `__init__` of a
scikit-learn estimator (one per hyperparameter) take what their interface needs, and so do the
functions of `MANY_PARAMETERS`."""
MANY_PARAMETERS = {
    "repro/skill/charts.py::analyze_charts": "keyword options with defaults, as an estimator's",
}


def _parameters(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = node.args
    names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
    own = names[1:] if names[:1] in (["self"], ["cls"]) else names
    return len(own) + (a.vararg is not None) + (a.kwarg is not None)


def test_functions_take_few_parameters():
    many = []
    for module, path in MODULES.items():
        rel = str(path.relative_to(ROOT))
        tree = _tree(path)
        estimators = {
            id(item)
            for cls in ast.walk(tree)
            if isinstance(cls, ast.ClassDef)
            and any("BaseEstimator" in ast.unparse(base) for base in cls.bases)
            for item in cls.body
            if isinstance(item, ast.FunctionDef) and item.name == "__init__"
        }
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            command = module.startswith("repro.cli") and bool(node.decorator_list)
            if command or id(node) in estimators or f"{rel}::{node.name}" in MANY_PARAMETERS:
                continue
            if _parameters(node) > MAX_PARAMETERS:
                many.append(f"{rel}:{node.lineno} {node.name}: {_parameters(node)} parameters")
    assert not many, "\n".join(many)


VIEW = "repro.present.view"
ANALYSIS_ONLY = ("repro.learning.engine", "repro.skill.charts")
"""What the Rerun view may not import: it draws what the analysis computed (the charts, the
skill's simulated throws: `repro.skill.analysis`) and is handed the results."""


def test_the_view_draws_and_does_not_compute():
    view = [m for m in MODULES if m == VIEW or m.startswith(VIEW + ".")]
    assert len(view) > 1, f"{VIEW} is a package of several modules"
    found = [
        f"{MODULES[m].relative_to(ROOT)}:{line} imports {target}"
        for m in view
        for target, line, _ in _imports(MODULES[m])
        if target in ANALYSIS_ONLY
    ]
    assert not found, "\n".join(found)


@pytest.mark.parametrize(
    "package", [p for p in LAYERS if p.startswith("repro.") and p != "repro.cli"]
)
def test_each_stage_says_what_it_holds_and_may_import(package):
    init = ROOT / package.replace(".", "/") / "__init__.py"
    doc = ast.get_docstring(ast.parse(init.read_text())) or ""
    assert "import" in doc.lower(), (
        f"{init.relative_to(ROOT)}: its docstring says what it may import"
    )


PURE_LEARNERS = ("repro.learning.power", "repro.learning.creps")
"""The policy-search algorithms on the learning stage: arrays in, arrays out. They import no
project module, no simulator and no I/O; the engine and the drivers (`repro.learning.experiment`,
`repro.learning.creps_dart`) run the rollouts."""
PURE_IMPORTS = {"__future__", "collections", "dataclasses", "math", "typing", "numpy", "scipy"}


@pytest.mark.parametrize("module", PURE_LEARNERS)
def test_the_learners_are_pure(module):
    path = MODULES[module]
    assert _layer(module) == LAYERS.index("repro.learning")
    assert not list(_imports(path)), f"{module} imports a project module"
    found = set()
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module.split(".")[0])
    assert found <= PURE_IMPORTS, f"{module} imports {sorted(found - PURE_IMPORTS)}"


def test_the_readme_maps_every_package_in_one_line():
    text = (ROOT / "README.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    for package in LAYERS:
        folder = package.replace(".", "/") + "/"
        named = [row for row in rows if row.startswith(f"| `{folder}`")]
        assert len(named) == 1, f"README.md's map of the code has {len(named)} rows for {folder}"


TOML_READERS = {"repro.core.config"}
"""The one module that parses TOML: the configuration, which every resolved config (a
recording's too, through `repro.recording.recorded_config`) is read through."""


def test_configs_are_parsed_in_one_place():
    found = set()
    for module, path in MODULES.items():
        for node in ast.walk(_tree(path)):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            if "tomllib" in names:
                found.add(module)
    assert found <= TOML_READERS, f"TOML parsed outside repro.core.config: {found - TOML_READERS}"


PRIVATE_ACROSS_MODULES: dict[str, str] = {}
"""The ``_private`` names one project module may still use from another, as
``"importer: module.name"`` with the reason: none (a name used across modules is part of its
module's interface, so it has a public name). An entry may only ever leave; a new one needs a
reason no public name can give."""


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _private_uses(module: str, path: Path):
    """(line, "module.name") of every ``_private`` name of another project module that
    ``module`` uses: ``from m import _name`` and ``m._name`` (``m`` bound to a project module
    by an import)."""
    tree = _tree(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    bound: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # a relative import, resolved against the importer's package
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            if _resolve(base) is None:
                continue
            for alias in node.names:
                if f"{base}.{alias.name}" in MODULES:
                    bound[alias.asname or alias.name] = f"{base}.{alias.name}"
                elif _private(alias.name) and base != module:
                    yield node.lineno, f"{base}.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.asname and alias.name in MODULES:
                    bound[alias.asname] = alias.name
                elif not alias.asname and alias.name.split(".")[0] in MODULES:
                    bound[alias.name.split(".")[0]] = alias.name.split(".")[0]
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        chain, value = [node.attr], node.value
        while isinstance(value, ast.Attribute):
            chain.insert(0, value.attr)
            value = value.value
        if not isinstance(value, ast.Name) or value.id not in bound:
            continue
        target = bound[value.id]
        while chain and f"{target}.{chain[0]}" in MODULES:
            target = f"{target}.{chain.pop(0)}"
        # only the outermost attribute of a chain is counted, so `m._x.y` counts once
        if len(chain) == 1 and _private(chain[0]) and target != module:
            yield node.lineno, f"{target}.{chain[0]}"


def test_private_names_stay_inside_their_module():
    found = {
        f"{module}: {name}": f"{path.relative_to(ROOT)}:{line}"
        for module, path in MODULES.items()
        for line, name in _private_uses(module, path)
    }
    new = [
        f"{where} uses {key.split(': ')[1]}"
        for key, where in found.items()
        if key not in PRIVATE_ACROSS_MODULES
    ]
    assert not new, (
        "a _private name used from another module: give it a public name, or keep it in its "
        "module\n" + "\n".join(sorted(new))
    )
    gone = sorted(set(PRIVATE_ACROSS_MODULES) - set(found))
    assert not gone, f"allowed but no longer used, remove from PRIVATE_ACROSS_MODULES: {gone}"


def test_private_uses_are_found_in_every_form(tmp_path):
    source = tmp_path / "example.py"
    source.write_text(
        "import repro.core.config as cfg\n"
        "import repro.core.commands\n"
        "from repro.core import safeio\n"
        "from repro.core.safeio import _a, atomic_output\n"
        "from .safeio import _f\n"
        "safeio._b, cfg._c.d, repro.core.commands._e, other._g, safeio.__doc__\n"
    )
    found = sorted(name for _, name in _private_uses("repro.core.example", source))
    assert found == [
        "repro.core.commands._e",
        "repro.core.config._c",
        "repro.core.safeio._a",
        "repro.core.safeio._b",
        "repro.core.safeio._f",
    ]


def test_test_modules_share_helpers_not_each_other():
    """What two test modules share lives in a helper module of tests/ (sweep_stubs.py,
    metrics_stub.py, ...): a test module imported by another brings its tests and its
    module-level set-up into that module."""
    found = []
    for path in sorted((ROOT / "tests").glob("test_*.py")):
        for node in ast.walk(_tree(path)):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            found += [f"{path.name}: {n}" for n in names if n.startswith("tests.test_")]
    assert found == []
