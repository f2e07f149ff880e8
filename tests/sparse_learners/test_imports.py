"""sparse_learners is generic: it never imports pursuit_env."""

import ast
import pathlib
import subprocess
import sys

import sparse_learners

PACKAGE = pathlib.Path(sparse_learners.__file__).parent


def test_import_does_not_pull_in_pursuit_env():
    code = (
        "import sys, sparse_learners, sparse_learners.engine, sparse_learners.kernels, sparse_learners.spaces\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'pursuit_env'))\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'sparse_learners'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[0] == "[]"
    assert "sparse_learners.learners" in out[1]  # the check ran on the real package


def _imported_modules(path):
    names = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            names.append(node.module or "")
        elif isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None)) in (
                "import_module", "__import__"):
            names += [arg.value for arg in node.args if isinstance(arg, ast.Constant) and isinstance(arg.value, str)]
    return names


def test_no_module_imports_pursuit_env():
    files = sorted(PACKAGE.rglob("*.py"))
    assert {f.name for f in files} >= {"__init__.py", "learners.py", "kernels.py", "engine.py", "spaces.py"}
    offenders = {str(f.relative_to(PACKAGE)): m for f in files for m in _imported_modules(f) if "pursuit_env" in m}
    assert offenders == {}
    assert "numpy" in _imported_modules(PACKAGE / "learners.py")  # the scan sees imports
