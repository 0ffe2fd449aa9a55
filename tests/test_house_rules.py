"""The house rules of `dolfinx_pfem/` (issue 22), read from the source with `ast` and `tokenize`.

- A module has at most 600 lines and a function (method, nested function) at most 80, its `def` line to its
  last line. The modules and functions that break the rule today are listed below; a new offender fails.
- No comment or docstring points to a design document outside the repository ("DESIGN §…"): it states the
  thing itself.
- The modules every scene shares, `plots.py` and `analytic.py`, import nothing from `scenes/`.
"""

from __future__ import annotations

import ast
import io
import pathlib
import re
import tokenize

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "dolfinx_pfem"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80

# The offenders of today (none). THIS LIST MUST ONLY SHRINK: split an offender and delete its entry (the second test
# fails while a listed name no longer offends); never add one, split the new code instead.
ALLOWED_LONG_MODULES: set[str] = set()
ALLOWED_LONG_FUNCTIONS: set[str] = set()

DESIGN_POINTER = re.compile(r"DESIGN(\.md)?\s*§")


def _modules():
    return sorted(PACKAGE.rglob("*.py"))


def _name(path: pathlib.Path) -> str:
    return path.relative_to(PACKAGE).as_posix()


def _functions(tree: ast.AST, prefix: str = ""):
    """(qualified name, lines) of every function below `tree`, methods as Class.method, nested as outer.inner."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield prefix + node.name, node.end_lineno - node.lineno + 1
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")
        else:
            yield from _functions(node, prefix)


def _offenders() -> tuple[dict[str, int], dict[str, int]]:
    modules, functions = {}, {}
    for path in _modules():
        text = path.read_text(encoding="utf-8")
        lines = len(text.splitlines())
        if lines > MAX_MODULE_LINES:
            modules[_name(path)] = lines
        for name, length in _functions(ast.parse(text, filename=str(path))):
            if length > MAX_FUNCTION_LINES:
                functions[f"{_name(path)}::{name}"] = length
    return modules, functions


@pytest.mark.serial
def test_no_new_long_module_or_function():
    modules, functions = _offenders()
    new_modules = {name: n for name, n in modules.items() if name not in ALLOWED_LONG_MODULES}
    new_functions = {name: n for name, n in functions.items() if name not in ALLOWED_LONG_FUNCTIONS}
    assert not new_modules, f"modules over {MAX_MODULE_LINES} lines (split them by job): {new_modules}"
    assert not new_functions, f"functions over {MAX_FUNCTION_LINES} lines (split them): {new_functions}"


@pytest.mark.serial
def test_allow_list_names_only_current_offenders():
    modules, functions = _offenders()
    stale = sorted((ALLOWED_LONG_MODULES - set(modules)) | (ALLOWED_LONG_FUNCTIONS - set(functions)))
    assert not stale, f"no longer over the limit (or renamed): delete from the allow-list: {stale}"


def _comments_and_docstrings(path: pathlib.Path):
    """(line, text) of every comment and docstring of a module."""
    text = path.read_text(encoding="utf-8")
    for token in tokenize.generate_tokens(io.StringIO(text).readline):
        if token.type == tokenize.COMMENT:
            yield token.start[0], token.string
    for node in ast.walk(ast.parse(text, filename=str(path))):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            docstring = ast.get_docstring(node, clean=False)
            if docstring is not None:
                yield (node.body[0].lineno, docstring)


@pytest.mark.serial
def test_no_comment_points_to_a_design_document():
    hits = [f"{_name(path)}:{line}" for path in _modules()
            for line, text in _comments_and_docstrings(path) if DESIGN_POINTER.search(text)]
    assert not hits, f"comments or docstrings pointing to 'DESIGN §' (state the thing itself): {hits}"


@pytest.mark.serial
def test_the_checks_see_what_they_look_for(tmp_path):
    """The readers find a long nested method and a pointer in a comment and in a docstring."""
    body = "\n".join(f"            x = {k}" for k in range(MAX_FUNCTION_LINES))
    source = (f'"""See DESIGN §5."""\n\n\nclass A:\n    def f(self):\n        def g():\n{body}\n'
              '        return g\n# DESIGN.md §4\n')
    path = tmp_path / "sample.py"
    path.write_text(source, encoding="utf-8")
    lengths = dict(_functions(ast.parse(source)))
    assert lengths["A.f.g"] == MAX_FUNCTION_LINES + 1 and lengths["A.f"] == MAX_FUNCTION_LINES + 3
    comment_line = source.splitlines().index("# DESIGN.md §4") + 1
    found = sorted(line for line, text in _comments_and_docstrings(path) if DESIGN_POINTER.search(text))
    assert found == [1, comment_line], found


def _imported_modules(path: pathlib.Path) -> set[str]:
    """Every module a source file imports (at any depth), by its dotted name."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.serial
def test_shared_modules_import_no_scene():
    """plots.py and analytic.py serve every scene, so they import none (no import cycle with the scenes' figures)."""
    for name in ("plots.py", "analytic.py"):
        scenes = sorted(m for m in _imported_modules(PACKAGE / name) if m.startswith("dolfinx_pfem.scenes"))
        assert not scenes, f"{name} imports {scenes}"
