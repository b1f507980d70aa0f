"""The code's own rules, checked by the test command: ruff (with numpy-style docstrings on
every public function and class), the import-linter contracts (imports only go down:
formats < config < geometry < instrument < beams < simulate | studies < ingest < infer <
products < report < workflow < cli; the report free of the sampler, the orchestration and
Dask; the posterior products layered; the forward studies independent), the beam
registry owning the model kinds, no import circle between modules, and imports at the top
of modules except the heavy optional packages (``HEAVY``)."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


def _tool(name: str) -> str:
    exe = Path(sys.executable).with_name(name)
    path = str(exe) if exe.exists() else shutil.which(name)
    assert path, f"{name} is not installed (it is in the [test] extra)"
    return path


def test_ruff_passes():
    res = subprocess.run(
        [_tool("ruff"), "check", "src", "tests", "benchmarks", "scripts", "examples"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]


def test_imports_only_go_down_the_layers():
    res = subprocess.run(
        [_tool("lint-imports"), "--no-cache"], cwd=ROOT, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    # every contract of pyproject.toml ran and none broke
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text())
    n = len(doc["tool"]["importlinter"]["contracts"])
    assert n >= 5 and f"{n} kept, 0 broken" in res.stdout


#: Spellings of the model-kind grammar and of the kind lists, allowed only in the registry.
_KIND_LITERALS = (
    re.compile(r"hermite\(\\d"),  # a regex of the grammar, hermite(\d+)w?
    re.compile(r'f"hermite\{'),  # a kind built by hand, f"hermite{n}"
    re.compile(r"""["']hermite[0-9]w?["']"""),  # a kind named as a literal
    re.compile(r"""(choices=|in |= )\(["']elliptical["'], ["']circular["']"""),  # kinds listed
)


def test_model_kinds_are_spelled_only_in_the_registry():
    """The kinds and the ``hermite<n>[w]`` grammar appear in beams/registry.py alone."""
    registry = ROOT / "src" / "beaminfer" / "beams" / "registry.py"
    assert any(p.search(registry.read_text()) for p in _KIND_LITERALS[:2])
    found = []
    for path in sorted((ROOT / "src" / "beaminfer").rglob("*.py")):
        if path == registry:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if any(p.search(code) for p in _KIND_LITERALS):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not found, "model kinds spelled outside beams/registry.py:\n" + "\n".join(found)


def test_command_modules_are_thin():
    """Each command module only parses arguments and calls the library (about 80 lines)."""
    long = {}
    for path in sorted((ROOT / "src" / "beaminfer" / "cli").glob("*.py")):
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
        if len(lines) > 80:
            long[path.name] = len(lines)
    assert not long, f"command modules over 80 non-blank lines: {long}"


def test_no_global_state_changed_on_import():
    """Importing every module leaves JAX in float32 and matplotlib's backend unset."""
    code = (
        "import importlib, pkgutil, sys, beaminfer\n"
        "names = [m.name for m in pkgutil.walk_packages(beaminfer.__path__, 'beaminfer.')\n"
        "         if not m.name.endswith('__main__')]\n"
        "for n in names: importlib.import_module(n)\n"
        "import jax\n"
        "assert not jax.config.jax_enable_x64, 'float64 switched on by an import'\n"
        "mpl = sys.modules.get('matplotlib')\n"
        "assert mpl is None or mpl.rcParams._get_backend_or_none() is None, 'backend chosen'\n"
        "print(len(names))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={"PATH": "/usr/bin:/bin", "MPLBACKEND": ""},
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert int(res.stdout.split()[-1]) > 50


#: Third-party packages heavy enough to import only in the function that needs them
#: (``benchmarks/bench_import_cost.py``, figures in docs/benchmarks.md): the optional
#: machinery, whatever it costs (the sampler: jax, jaxlib, numpyro, arviz, corner; the
#: ensembles' Dask; the figures' matplotlib, and healpy, which loads it), and the numerical
#: packages whose import costs at least three times numpy's 0.12 s of CPU (xarray, which
#: loads pandas, 0.7 s; scipy.optimize 0.6 s and scipy.stats 1.2 s; astropy.units, .time
#: and .coordinates 0.46-0.77 s). Kept out of the modules' tops they leave
#: ``beaminfer --help`` and a refused argument at numpy's cost: the parsers' defaults come
#: from library modules. numpy, h5py (0.17-0.22 s), celerite2, ducc0 and tqdm are not
#: heavy: they go at the top of the modules that use them.
HEAVY = frozenset(
    {
        "jax",
        "jaxlib",
        "numpyro",
        "dask",
        "distributed",
        "matplotlib",
        "arviz",
        "corner",
        "healpy",
        "xarray",
        "pandas",
        "scipy",
        "astropy",
    }
)
#: Optional packages, absent from a plain install (the ``[jpl]`` extra; psutil, which
#: the window's memory check falls back from): imported where used.
OPTIONAL = frozenset({"jplephem", "skyfield", "skyfield_data", "psutil"})
#: The edge of the house, which may import anything where it is used (only parses, or
#: is the lazily imported public API).
EDGE = ("beaminfer.cli", "beaminfer.api")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    return ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")


def _loaded_only_if_present(node: ast.If) -> str | None:
    """The package of ``if "pkg" in sys.modules:``, whose imports load nothing new."""
    t = node.test
    if (
        isinstance(t, ast.Compare)
        and isinstance(t.left, ast.Constant)
        and isinstance(t.ops[0], ast.In)
        and ast.unparse(t.comparators[0]) == "sys.modules"
    ):
        return str(t.left.value).split(".")[0]
    return None


def _catches_import_error(node: ast.Try) -> bool:
    """Whether ``try: ... except ImportError`` (an optional or platform package)."""
    return any(
        h.type is not None
        and re.search(r"\b(ImportError|ModuleNotFoundError)\b", ast.unparse(h.type))
        for h in node.handlers
    )


class _ImportMap:
    """The package's modules, each with what it imports when it is imported (the module
    level: ``if TYPE_CHECKING`` blocks excluded) and the imports inside its functions."""

    def __init__(self) -> None:
        paths = sorted((SRC / "beaminfer").rglob("*.py"))
        self.modules = {_module_name(p): p for p in paths}
        self.packages = {_module_name(p) for p in paths if p.name == "__init__.py"}
        self.top: dict[str, set[str]] = {}
        self.named: dict[str, set[str]] = {}
        self.inner: dict[str, list[ast.stmt]] = {}
        for name, path in self.modules.items():
            top: list[ast.stmt] = []
            inner: list[ast.stmt] = []
            self._collect(ast.parse(path.read_text()).body, top, inner, None)
            self.top[name] = {t for node in top for t in self.targets(node, name)}
            self.named[name] = {t for node in top for t in self.targets(node, name, False)}
            self.inner[name] = inner

    def _collect(self, body, top, inner, where) -> None:
        """Sort the imports of ``body``: ``where`` is None at module level, else what a
        function's block lets load nothing new (a package name under ``if "pkg" in
        sys.modules``, ``"*"`` under ``try: ... except ImportError``, else ``""``)."""
        for node in body:
            if isinstance(node, ast.Import | ast.ImportFrom):
                if where is None:
                    top.append(node)
                elif where not in ("*", _top_package(node)):
                    inner.append(node)
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                self._collect(node.body, top, inner, where or "")
            elif isinstance(node, ast.If) and _is_type_checking(node):
                continue
            else:
                guard = None
                if where is not None and isinstance(node, ast.If):
                    guard = _loaded_only_if_present(node)
                elif (
                    where is not None and isinstance(node, ast.Try) and _catches_import_error(node)
                ):
                    guard = "*"
                for field in ("body", "orelse", "finalbody", "handlers"):
                    block = getattr(node, field, None)
                    if isinstance(block, list):
                        self._collect(
                            block, top, inner, guard if guard and field == "body" else where
                        )

    def targets(self, node: ast.stmt, module: str, packages: bool = True) -> list[str]:
        """The modules ``node`` runs: the module it names (``from p import name`` runs
        ``p.name`` too when that is a module) and, with ``packages``, each package on
        the way."""
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            base = node.module or ""
            if node.level:
                here = module.split(".") if module in self.packages else module.split(".")[:-1]
                here = here[: len(here) - node.level + 1]
                base = ".".join([*here, *([node.module] if node.module else [])])
            names = [base, *(f"{base}.{a.name}" for a in node.names)]
        out = []
        for name in names:
            parts = name.split(".")
            for i in range(1 if packages else len(parts), len(parts) + 1):
                prefix = ".".join(parts[:i])
                if prefix in self.modules or parts[0] != "beaminfer":
                    out.append(prefix)
        return out

    def heavy(self) -> set[str]:
        """The modules that import a heavy package when imported, directly or through
        other modules (a fixed point, circles included)."""
        heavy = {m for m, ts in self.top.items() if any(t.split(".")[0] in HEAVY for t in ts)}
        grown = True
        while grown:
            new = {m for m, ts in self.top.items() if m not in heavy and ts & heavy}
            heavy |= new
            grown = bool(new)
        return heavy


def _top_package(node: ast.stmt) -> str:
    name = node.names[0].name if isinstance(node, ast.Import) else (node.module or "")
    return name.split(".")[0]


def test_imports_are_at_the_top_unless_heavy():
    """Below the cli/api edge, an import inside a function is one of a heavy package
    (``HEAVY``: JAX, Dask, matplotlib, ...), of a module that imports one, or of an
    optional extra; every other import is at the top of its module."""
    imports = _ImportMap()
    heavy = imports.heavy()
    assert {"beaminfer.infer.sample", "beaminfer.workflow.dask_session"} <= heavy
    assert "beaminfer.errors" not in heavy and "beaminfer.beams.registry" not in heavy
    lazy_ok = HEAVY | OPTIONAL
    found = []
    for name, nodes in sorted(imports.inner.items()):
        if name.startswith(EDGE):
            continue
        for node in nodes:
            targets = imports.targets(node, name)
            if not any(t in heavy or t.split(".")[0] in lazy_ok for t in targets):
                path = imports.modules[name].relative_to(ROOT)
                found.append(f"{path}:{node.lineno}: {ast.unparse(node)}")
    assert not found, (
        f"{len(found)} imports inside functions that belong at the top of their module "
        "(their target imports nothing heavy):\n" + "\n".join(found)
    )


def test_no_import_circle_between_modules():
    """No two modules import each other at module level, directly or round a circle (a
    package is not in a circle with its own submodules for being run before them, only
    when a submodule imports a name from it)."""
    imports = _ImportMap()
    graph = {
        m: {t for t in ts if t in imports.modules and t != m and not m.startswith(f"{t}.")}
        | {t for t in imports.named[m] if t in imports.modules and t != m}
        for m, ts in imports.top.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not circles, f"modules importing each other at module level: {circles}"


def test_help_and_a_refused_argument_load_no_heavy_package():
    """``beaminfer --help`` builds every sub-command's parser, and an argument error
    stops there: neither loads JAX, Dask, matplotlib, scipy, astropy or xarray."""
    code = (
        "import sys\nfrom beaminfer.cli import main\n"
        "for argv in (['--help'], ['budget', '--no-such-option']):\n"
        "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
        f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({sorted(HEAVY)!r})))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.splitlines()[-1] == "[]", res.stdout[-500:]


#: Folders of tests/ that are not a source folder: data files and the recorded golden values.
NOT_SOURCE_FOLDERS = {"data", "golden", "__pycache__"}


def test_tests_mirror_the_source_folders():
    """Every folder of tests/ is a source folder of beaminfer, and test file names are unique.

    pytest imports test modules by their base name (no ``__init__.py`` in tests/), so two
    ``test_x.py`` in two folders would collide; a folder named after no source folder would
    hold tests whose room is unclear.
    """
    source = {p.name for p in (ROOT / "src" / "beaminfer").iterdir() if p.is_dir()}
    folders = {p.name for p in (ROOT / "tests").iterdir() if p.is_dir()} - NOT_SOURCE_FOLDERS
    assert folders <= source, f"test folders without a source folder: {sorted(folders - source)}"
    names = [p.name for p in (ROOT / "tests").rglob("test_*.py")]
    repeated = sorted({n for n in names if names.count(n) > 1})
    assert not repeated, f"test file names used twice: {repeated}"
    assert not list((ROOT / "tests").rglob("__init__.py")), "tests/ holds no __init__.py"


#: keyword arguments with which ``Client(...)`` or ``LocalCluster(...)`` starts a cluster
_STARTS_A_CLUSTER = {"n_workers", "processes", "threads_per_worker"}


def test_no_cluster_binds_the_fixed_dashboard_port():
    """Every Dask cluster the tests and benchmarks start listens on a free port.

    ``dashboard_address=None`` in ``LocalCluster`` or ``Client`` still serves Dask's HTTP
    endpoints, on the fixed port 8787: two pytest-xdist workers (or a user's own cluster)
    then fight over it and Dask's "Port 8787 is already in use" warning fails the test
    (a clean CI clone failed so). The package's ``local_cluster`` maps None to a free port.
    """
    bad = []
    for path in [*(ROOT / "tests").rglob("*.py"), *(ROOT / "benchmarks").rglob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if not isinstance(node, ast.Call):
                continue
            name = getattr(node.func, "id", getattr(node.func, "attr", ""))
            keywords = {k.arg: k.value for k in node.keywords}
            if name not in {"Client", "LocalCluster"}:
                continue
            if name == "Client" and not _STARTS_A_CLUSTER & set(keywords):
                continue  # connects to a running scheduler or cluster
            address = keywords.get("dashboard_address")
            free = (
                isinstance(address, ast.Constant)
                and isinstance(address.value, str)
                and address.value.endswith(":0")
            )
            if not free:
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not bad, f"Dask clusters without dashboard_address='127.0.0.1:0': {bad}"


def test_tests_do_not_import_each_other():
    """A test module imports no other test module: shared code lives in tests/helpers.py or a
    named module beside it (ensembles, psd_synthesis, horizons_tables, litebird_files).

    pytest puts a test file's folder on sys.path only when it collects that file, so
    ``from test_x import ...`` across folders works in a full run and fails when one folder
    runs alone (``pytest tests/cli`` failed so).
    """
    bad = []
    for path in (ROOT / "tests").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            bad += [
                f"{path.relative_to(ROOT)}:{node.lineno} {n}"
                for n in names
                if n.startswith("test_")
            ]
    assert not bad, f"test modules imported by others: {bad}"


def _marks_slow(decorators) -> bool:
    """Whether a decorator list holds ``pytest.mark.slow`` (bare or called)."""
    for dec in decorators:
        target = dec.func if isinstance(dec, ast.Call) else dec
        if isinstance(target, ast.Attribute) and target.attr == "slow":
            return True
    return False


def test_the_fast_tier_keeps_a_test_of_every_module():
    """Every test module has a test outside ``@pytest.mark.slow`` (CONTRIBUTING.md): the
    fast tier still runs each module's code, and a module whose only test is slow gets
    a cheaper check of its claim."""
    only_slow = []
    for path in sorted((ROOT / "tests").rglob("test_*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        if any(
            isinstance(node, ast.Assign)
            and any(getattr(t, "id", None) == "pytestmark" for t in node.targets)
            and "slow" in ast.unparse(node.value)
            for node in tree.body
        ):
            only_slow.append(str(path.relative_to(ROOT)))
            continue
        tests = [
            node
            for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.name.startswith("test_")
        ]
        if tests and all(_marks_slow(t.decorator_list) for t in tests):
            only_slow.append(str(path.relative_to(ROOT)))
    assert not only_slow, f"test modules with slow tests only: {only_slow}"
