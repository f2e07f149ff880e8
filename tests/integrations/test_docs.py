"""docs/integrations.md's programs run as they stand: no glue beyond what the page shows.

Every ``python`` code block that imports ``pursuit_env`` is a complete program; each runs as a
script in a new interpreter, as a user would run it (BenchMARL, for one, pickles classes of
``__main__``), and skips when one of its libraries is not installed (the other venv has it).
"""

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parents[2] / "docs" / "integrations.md"
_BLOCK = re.compile(r"^```python\n(.*?)^```", re.DOTALL | re.MULTILINE)
_SECTION = re.compile(r"^## (.+)$", re.MULTILINE)


def programs():
    """``(id, code)`` of each complete program, the id its section's title and its place there."""
    text = PAGE.read_text()
    sections = [(m.start(), m.group(1)) for m in _SECTION.finditer(text)]
    found, count = [], {}
    for block in _BLOCK.finditer(text):
        code = block.group(1)
        if "from pursuit_env import" not in code:
            continue  # a fragment (e.g. one changed line), shown beside a full program
        section = [title for start, title in sections if start < block.start()][-1]
        count[section] = count.get(section, 0) + 1
        found.append((f"{section} #{count[section]}", code))
    return found


PROGRAMS = programs()


def test_the_page_has_a_program_for_every_library():
    sections = {name.rsplit(" #", 1)[0] for name, _ in PROGRAMS}
    assert sections == {"SuperSuit + Stable-Baselines3", "Tianshou", "AgileRL", "TorchRL", "BenchMARL", "Ray RLlib"}


_TRY_IMPORTS = """
import importlib, sys
for name in sys.argv[1:]:
    try:
        importlib.import_module(name)
    except ImportError as error:
        print(f"{name} ({error})")
"""


def missing_modules(code):
    """The modules that ``code`` imports (as written: ``ray.rllib``, not only ``ray``) that
    this interpreter cannot import, each with the reason (``ray.rllib`` without its extra's
    dependencies is found but fails to import); tried in a child, which keeps them out of
    the test process."""
    names = set()
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module)
    absent = sorted({name.split(".")[0] for name in names if importlib.util.find_spec(name.split(".")[0]) is None})
    present = sorted(name for name in names if name.split(".")[0] not in absent)
    tried = subprocess.run([sys.executable, "-c", _TRY_IMPORTS, *present], capture_output=True, text=True, timeout=300)
    return absent + tried.stdout.splitlines()


@pytest.mark.parametrize("code", [code for _, code in PROGRAMS], ids=[name for name, _ in PROGRAMS])
def test_program_runs(code, tmp_path):
    missing = missing_modules(code)
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (make test-integrations installs it)")
    script = tmp_path / "program.py"
    script.write_text(code)
    # One torch thread, as the page advises for small machines (conftest does it in-process);
    # SB3's per-learn() log folder in the test's directory, not in /tmp.
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "SB3_LOGDIR": str(tmp_path)}
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=environment, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, f"the program failed:\n{done.stderr[-3000:]}"
