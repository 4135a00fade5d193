"""The code's own rules, checked on its source: imports run one way (no cycle in src/), functions
and modules stay short enough to read, and configuration travels as the schema's models."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from graftbench import profile_schema
from graftbench.engine.hashing import _imports

ROOT = Path(__file__).resolve().parents[1]
MAX_FUNCTION_LINES = 60
MAX_CLASS_LINES = 300
MAX_MODULE_LINES = 450


def _modules(root: Path) -> dict[str, Path]:
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _import_graph() -> dict[str, set[str]]:
    """Module -> the modules of src/ it imports (at top level, in a function or for typing alike);
    a module's own parent packages, which importing it runs anyway, are not edges."""
    modules = _modules(ROOT / "src")
    graph = {}
    for name, path in modules.items():
        deps = set()
        for found in _imports(name, path, {"graftbench"}):
            parts = found.split(".")
            target = next(
                (".".join(parts[:i]) for i in range(len(parts), 0, -1) if ".".join(parts[:i]) in modules), None
            )
            if target and target != name and not name.startswith(target + "."):
                deps.add(target)
        graph[name] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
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
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_imports_of_src_run_one_way():
    assert _cycles(_import_graph()) == []


def test_the_cycle_check_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _python_files() -> list[Path]:
    return sorted([*(ROOT / "src").rglob("*.py"), *(ROOT / "stages").rglob("*.py")])


def test_functions_and_modules_stay_short():
    too_long = []
    for path in _python_files():
        text = path.read_text()
        rel = path.relative_to(ROOT).as_posix()
        if len(text.splitlines()) > MAX_MODULE_LINES:
            too_long.append(f"{rel}: {len(text.splitlines())} lines (module)")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
                start = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                lines = node.end_lineno - start + 1  # decorators to the last line, nested code included
                limit = MAX_CLASS_LINES if isinstance(node, ast.ClassDef) else MAX_FUNCTION_LINES
                if lines > limit:
                    too_long.append(f"{rel}:{node.lineno} {node.name}: {lines} lines")
    assert too_long == [], (
        f"split these (functions <= {MAX_FUNCTION_LINES}, classes <= {MAX_CLASS_LINES}, "
        f"modules <= {MAX_MODULE_LINES} lines)"
    )


# parameter names that mean a configuration section (profile_schema's models)
CONFIG_NAMES = {
    "cfg",
    "config",
    "profile",
    "train",
    "optimizer",
    "precision",
    "backbone",
    "backbones",
    "batch",
    "pretrain",
    "encoder",
    "encoders",
    "suites",
    "bootstrap",
    "calibration",
    "executor",
}


def test_no_function_takes_a_configuration_dict_where_the_schema_has_a_model():
    """A parameter that names a configuration section (`train`, `backbone`, `encoders`, `*_cfg`, ...)
    is annotated with the schema's model, not `dict`: a section reaches the code that uses it as
    the schema typed it, defaults filled in. The engine is exempt: it knows no schema, and reads
    the validated profile document generically."""
    models = {name for name, value in vars(profile_schema).items() if isinstance(value, type)}
    offenders = []
    for path in _python_files():
        if "engine" in path.relative_to(ROOT).parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for arg in [*node.args.posonlyargs, *node.args.args, *node.args.kwonlyargs]:
                annotation = ast.unparse(arg.annotation) if arg.annotation else ""
                named = arg.arg in CONFIG_NAMES or arg.arg.endswith(("_cfg", "_config"))
                generic = annotation.split("[", 1)[0] in ("dict", "Mapping", "Any")
                if named and generic and not set(re.findall(r"\w+", annotation)) & models:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}({arg.arg}: {annotation})")
    assert offenders == []
