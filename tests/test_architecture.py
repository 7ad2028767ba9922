"""The package's rules, read statically from every module's imports (those inside functions too).

1. ``workflow`` never imports ``analysis``: it is what to run and the run-directory format,
   ``analysis`` is the physics on top. (``workflow/cli.py`` names the analysis commands as
   strings; a missing one is an error, tested below.)
2. Run directories are read through :class:`taplab.workflow.rundata.RunData`: ``h5py.File``
   is opened only by RunData and by the writers listed in :data:`H5_OPENERS`; the names of a
   run's files and groups (``run.h5``, ``params.json``, ``summary.json``, ``fit.json``,
   ``states/...``) are spelt only in ``workflow/layout.py``; the physics modules of
   ``analysis`` (all but ``pipeline/`` and the ``cmd_*`` commands) import neither h5py nor
   RunData nor the layout.
3. Nothing imports a ``cmd_*`` module: commands are leaves.
4. No module, test or benchmark uses another taplab module's ``_private`` names.
5. In-function imports are for heavy third-party packages only (:data:`HEAVY`), and the
   heaviest (:data:`DEFERRED`) are imported in functions only, so that ``taplab --help`` and
   a command's start stay fast; taplab's own modules and the standard library are imported
   at the top, unless a comment on the line names the import cycle it breaks.
6. The trap model (``analysis/trap/``) imports only numpy, scipy, the standard library,
   itself and ``taplab.workflow.errors``; matplotlib only in ``trap/figures.py``.
7. No module is over :data:`MAX_LINES` lines (:data:`TOO_LONG_FOR_NOW` aside).
8. The ``cmd_*`` modules hold no classes: argparse and printing only.
9. ``workflow`` and ``analysis`` never import the top-level package ``taplab`` (``api/``, the
   public face of the library for Python users), which sits on top of both.

The modules of ``api/`` (the package ``taplab`` itself) are held to rules 2-5 and 7 like the
others. Imports under ``if TYPE_CHECKING:`` never run: rule 5 does not apply to them.
"""

from __future__ import annotations

import ast
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"workflow": "taplab.workflow", "analysis": "taplab.analysis", "api": "taplab"}

#: Third-party packages whose import is deferred into the functions that need them.
HEAVY = {"h5py", "pyvista", "vtk", "vtkmodules", "matplotlib", "scipy", "pandas", "meshio",
         "tqdm", "PIL", "jinja2"}

#: Third-party packages imported inside functions only (each costs 0.1-1 s to import).
DEFERRED = {"h5py", "pyvista", "vtk", "vtkmodules", "matplotlib", "scipy", "pandas", "meshio"}

#: Modules allowed to call ``h5py.File``, and why.
H5_OPENERS = {
    "workflow/rundata.py": "the one reader of a run directory (and writer of /analysis, /fit)",
    "workflow/derived.py": "writes run.h5 from the segments; checks whether it opens",
    "workflow/ingest.py": "writes a segment's states.h5",
    "workflow/runner.py": "reads the prepared pack's bead volume from its segment",
    "analysis/pipeline/model.py": "writes `taplab model --h5 FILE`, the model's own file",
    "workflow/ledger.py": "writes and reads a ledger record's arrays (not a run directory)",
}

MAX_LINES = 500
#: Modules over MAX_LINES for now, and why.
TOO_LONG_FOR_NOW: dict[str, str] = {}

#: Names of a run's files and groups, spelt in workflow/layout.py only.
RUN_NAMES = re.compile(r"(^|/)(run\.h5|params\.json|summary\.json|fit\.json)$|^/?states/")


@dataclass(frozen=True)
class Module:
    path: Path
    rel: str  # relative to the repository root, e.g. "analysis/pipeline/fit.py"
    name: str  # dotted, e.g. "taplab.analysis.pipeline.fit" ("" for tests and scripts)
    tree: ast.Module
    lines: list[str]


def _dotted(rel: Path) -> str:
    parts = list(rel.with_suffix("").parts)
    if parts[0] not in PACKAGES:
        return ""
    parts[0:1] = PACKAGES[parts[0]].split(".")
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _load(where: tuple[str, ...]) -> list[Module]:
    out = []
    for top in where:
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT)
            text = path.read_text()
            out.append(Module(path, rel.as_posix(), _dotted(rel), ast.parse(text),
                              text.split("\n")))
    return out


PACKAGE_MODULES = _load(("workflow", "analysis", "api"))
ALL_MODULES = PACKAGE_MODULES + _load(("tests", "benchmarks"))


#: Where an import statement runs: at import time, inside a function, or never (type hints).
TOP, FUNCTION, TYPING = "top", "function", "typing"


def _type_checking(node: ast.AST) -> bool:
    """``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``)."""
    if not isinstance(node, ast.If):
        return False
    t = node.test
    return ((isinstance(t, ast.Name) and t.id == "TYPE_CHECKING")
            or (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"))


def _imports(mod: Module) -> list[tuple[ast.stmt, str, list[str], str]]:
    """Every import: (node, absolute module, imported names, where it runs: TOP, FUNCTION or
    TYPING)."""
    if mod.rel in _IMPORTS:
        return _IMPORTS[mod.rel]
    out: list[tuple[ast.stmt, str, list[str], str]] = []

    def visit(node: ast.AST, lazy: str) -> None:
        for n in ast.iter_child_nodes(node):
            if isinstance(n, ast.Import):
                out.extend((n, a.name, [], lazy) for a in n.names)
            elif isinstance(n, ast.ImportFrom):
                base = n.module or ""
                if n.level:  # relative: resolve against the module's package
                    pkg = mod.name.split(".")
                    if mod.path.name != "__init__.py":
                        pkg = pkg[:-1]
                    pkg = pkg[: len(pkg) - (n.level - 1)]
                    base = ".".join(pkg + ([base] if base else []))
                out.append((n, base, [a.name for a in n.names], lazy))
            if lazy == TOP and _type_checking(n):
                visit(n, TYPING)
            elif lazy == TOP and isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                ast.Lambda)):
                visit(n, FUNCTION)
            else:
                visit(n, lazy)

    visit(mod.tree, TOP)
    _IMPORTS[mod.rel] = out
    return out


_IMPORTS: dict[str, list[tuple[ast.stmt, str, list[str], str]]] = {}


def _targets(module: str, names: list[str]) -> list[str]:
    """The modules an import may bind: ``from a import b`` may be module ``a.b``."""
    return [module] + [f"{module}.{n}" for n in names]


def _where(mod: Module, node: ast.AST) -> str:
    return f"{mod.rel}:{node.lineno}: {mod.lines[node.lineno - 1].strip()}"


def _is_physics(mod: Module) -> bool:
    rel = mod.rel
    return (rel.startswith("analysis/") and not rel.startswith("analysis/pipeline/")
            and not Path(rel).name.startswith("cmd_"))


# --------------------------------------------------------------------------------- rule 1


def test_workflow_never_imports_analysis() -> None:
    bad = [_where(m, n) for m in PACKAGE_MODULES if m.rel.startswith("workflow/")
           for n, module, _names, _lazy in _imports(m)
           if module == "taplab.analysis" or module.startswith("taplab.analysis.")]
    assert bad == [], "workflow imports analysis:\n" + "\n".join(bad)


#: The modules of the public face (``api/``, the package ``taplab`` itself).
API_MODULES = {m.name for m in PACKAGE_MODULES if m.rel.startswith("api/")}
#: What ``from taplab import ...`` may take without importing the public face's modules.
SUBPACKAGES = {"workflow", "analysis", "inputs"}


def test_workflow_and_analysis_never_import_the_public_face() -> None:
    assert "taplab" in API_MODULES and len(API_MODULES) > 1, "api/ is not scanned"
    bad = []
    for m in PACKAGE_MODULES:
        if m.rel.startswith("api/"):
            continue
        for n, module, names, _ in _imports(m):
            if module == "taplab":
                hit = isinstance(n, ast.Import) or any(x not in SUBPACKAGES for x in names)
            else:
                hit = module in API_MODULES
            if hit:
                bad.append(_where(m, n))
    assert bad == [], ("workflow or analysis imports the top-level taplab package (api/), "
                       "which sits on top of both:\n" + "\n".join(bad))


def test_cli_lists_every_command_and_fails_loudly_on_a_missing_one(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from taplab.workflow import cli

    commands = {p.stem.removeprefix("cmd_") for m in PACKAGE_MODULES
                if (p := Path(m.rel)).name.startswith("cmd_")}
    listed = {name.rsplit(".", 1)[1].removeprefix("cmd_") for name in cli.COMMANDS}
    assert listed == commands, "every cmd_* module is listed in cli.COMMANDS, and only those"
    assert cli.main(["--help"]) == 0
    shown = capsys.readouterr().out
    for name in commands:
        assert re.search(rf"^\s+{name}\b", shown, re.M), f"taplab --help does not list {name}"
    monkeypatch.setattr(cli, "COMMANDS", (*cli.COMMANDS, "taplab.analysis.cmd_missing"))
    with pytest.raises(ImportError, match="cmd_missing"):
        cli.build_parser()


# --------------------------------------------------------------------------------- rule 2


def _h5py_file_calls(mod: Module) -> list[ast.Call]:
    file_names = {a.asname or a.name for n, module, names, _ in _imports(mod)
                  if module == "h5py" and isinstance(n, ast.ImportFrom)
                  for a in n.names if a.name == "File"}
    out = []
    for n in ast.walk(mod.tree):
        if isinstance(n, ast.Call):
            f = n.func
            if (isinstance(f, ast.Attribute) and f.attr == "File"
                    and isinstance(f.value, ast.Name) and f.value.id == "h5py"):
                out.append(n)
            elif isinstance(f, ast.Name) and f.id in file_names:
                out.append(n)
    return out


def test_only_rundata_and_the_writers_open_hdf5_files() -> None:
    bad = [_where(m, c) for m in PACKAGE_MODULES if m.rel not in H5_OPENERS
           for c in _h5py_file_calls(m)]
    assert bad == [], ("h5py.File outside RunData and the writers (read runs through "
                       "taplab.workflow.rundata.RunData):\n" + "\n".join(bad))
    for rel in H5_OPENERS:
        assert (ROOT / rel).is_file(), f"H5_OPENERS names {rel}, which does not exist"


def _docstrings(tree: ast.Module) -> set[int]:
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = n.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value,
                                                                     ast.Constant):
                out.add(id(body[0].value))
    return out


def test_run_file_and_group_names_are_spelt_in_layout_only() -> None:
    bad = []
    for m in PACKAGE_MODULES:
        if m.rel == "workflow/layout.py":
            continue
        skip = _docstrings(m.tree)
        for n in ast.walk(m.tree):
            if (isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in skip
                    and RUN_NAMES.search(n.value)):
                bad.append(_where(m, n))
    assert bad == [], ("a run's file or group name spelt outside workflow/layout.py (use "
                       "its constants, state_key, tap_name or RunData):\n" + "\n".join(bad))


def test_physics_modules_do_not_read_runs() -> None:
    banned = ("h5py", "taplab.workflow.rundata", "taplab.workflow.layout",
              "taplab.workflow.rundir", "taplab.workflow.derived")
    bad = [_where(m, n) for m in PACKAGE_MODULES if _is_physics(m)
           for n, module, names, _ in _imports(m)
           if any(t == b or t.startswith(b + ".") for t in _targets(module, names)
                  for b in banned)]
    assert bad == [], ("analysis modules outside pipeline/ and cmd_* work on arrays, not on "
                       "run directories:\n" + "\n".join(bad))


# --------------------------------------------------------------------------------- rule 3


def test_nothing_imports_a_command_module() -> None:
    bad = [_where(m, n) for m in ALL_MODULES
           for n, module, names, _ in _imports(m)
           if any(t.rsplit(".", 1)[-1].startswith("cmd_") for t in _targets(module, names))]
    assert bad == [], "cmd_* modules are imported by nobody but cli:\n" + "\n".join(bad)


# --------------------------------------------------------------------------------- rule 4


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def test_no_module_uses_another_modules_private_names() -> None:
    bad = []
    for m in ALL_MODULES:
        modules = set()  # names bound to taplab modules in this file
        for n, module, _names, _ in _imports(m):
            if not (module == "taplab" or module.startswith("taplab.")):
                continue
            if isinstance(n, ast.ImportFrom):
                for a in n.names:
                    if _private(a.name):
                        bad.append(_where(m, n))
                    modules.add(a.asname or a.name)
            else:
                for a in n.names:
                    modules.add(a.asname or a.name.split(".")[0])
        for n in ast.walk(m.tree):
            if (isinstance(n, ast.Attribute) and _private(n.attr)
                    and isinstance(n.value, ast.Name) and n.value.id in modules):
                bad.append(_where(m, n))
    assert bad == [], "another module's _private name used:\n" + "\n".join(sorted(set(bad)))


# --------------------------------------------------------------------------------- rule 5


def test_in_function_imports_are_heavy_third_party_packages_only() -> None:
    bad = []
    for m in PACKAGE_MODULES:
        for n, module, _names, lazy in _imports(m):
            if lazy != FUNCTION:
                continue
            top = module.split(".")[0]
            line = m.lines[n.lineno - 1] + m.lines[n.lineno - 2]
            if top in HEAVY or (top == "taplab" and "cycle" in line):
                continue
            bad.append(_where(m, n))
    assert bad == [], ("in-function import of a module that is not a heavy third-party "
                       "package (import it at the top, or say which cycle it breaks):\n"
                       + "\n".join(bad))


def test_the_heaviest_packages_are_imported_in_functions_only() -> None:
    bad = [_where(m, n) for m in PACKAGE_MODULES for n, module, _names, lazy in _imports(m)
           if lazy == TOP and module.split(".")[0] in DEFERRED]
    assert bad == [], ("module-level import of a package that every command (and taplab "
                       "--help) would then pay for:\n" + "\n".join(bad))


# --------------------------------------------------------------------------------- rule 6


def test_the_trap_model_depends_on_numpy_scipy_and_errors_only() -> None:
    bad = []
    for m in PACKAGE_MODULES:
        if not m.rel.startswith("analysis/trap/"):
            continue
        for n, module, _names, _ in _imports(m):
            top = module.split(".")[0]
            ok = (top in ("numpy", "scipy") or top in sys.stdlib_module_names
                  or module == "taplab.analysis.trap" or module.startswith("taplab.analysis.trap.")
                  or module == "taplab.workflow.errors"
                  or (top == "matplotlib" and m.rel == "analysis/trap/figures.py"))
            if not ok:
                bad.append(_where(m, n))
    assert bad == [], "the trap package imports beyond its rule:\n" + "\n".join(bad)


# --------------------------------------------------------------------------------- rule 7, 8


def test_no_module_is_too_long() -> None:
    long = {m.rel: len(m.lines) - (m.lines[-1] == "") for m in PACKAGE_MODULES}
    bad = [f"{rel}: {n} lines" for rel, n in sorted(long.items())
           if n > MAX_LINES and rel not in TOO_LONG_FOR_NOW]
    assert bad == [], f"modules over {MAX_LINES} lines (split along a real seam):\n" + \
        "\n".join(bad)


def test_commands_hold_no_classes() -> None:
    bad = [_where(m, n) for m in PACKAGE_MODULES if Path(m.rel).name.startswith("cmd_")
           for n in m.tree.body if isinstance(n, ast.ClassDef)]
    assert bad == [], "cmd_* modules parse arguments and print; library code goes to " \
        "analysis/pipeline/:\n" + "\n".join(bad)
