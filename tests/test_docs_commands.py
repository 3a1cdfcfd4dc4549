"""Every ```bash block of README.md and docs/*.md runs as written, in order, in a fresh copy of the repository.

Convention (docs/index.md, "Running the examples"): a command line ending in `# doc-test: skip (why)` needs
hardware or a display and is left out, continuation lines included; installation and test-suite commands
(SETUP below, after any `VAR=value` words) are left out because this test runs against the installed package.
Each page runs as one bash script (`set -e`), in its own copy of what a fresh clone holds (the files git tracks
or would add), so a page's blocks may build on each other; the script's process group is killed afterwards, so
a background emulator cannot outlive it. A page added to docs/ is picked up when the tests are collected.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
SKIP = "# doc-test: skip"
SETUP = ("python -m pip install", "python -m pytest")
FENCE = re.compile(r"^```bash\n(.*?)^```$", re.S | re.M)
ASSIGNMENT = re.compile(r"^(\s*[A-Za-z_][A-Za-z0-9_]*=\S*\s+)+")
LEFT_BEHIND = ("__pycache__", ".git", "out", "*.calibration.toml", "*.egg-info", ".venv", "build", "dist")

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="the examples are bash")


def logical_lines(block: str) -> list[str]:
    """The block's command lines, a line ending in a backslash joined with the next (heredoc bodies kept)."""
    lines, current = [], ""
    for line in block.splitlines():
        current += line + "\n"
        if not line.endswith("\\"):
            lines.append(current)
            current = ""
    return lines + ([current] if current else [])


def runnable(line: str) -> str:
    """The line as the test runs it: '' when marked skip; the SETUP parts of an `&&` chain dropped; indentation
    kept (a heredoc may hold Python)."""
    if SKIP in line:
        return ""
    parts = [part for part in line.rstrip("\n").split(" && ")
             if not ASSIGNMENT.sub("", part.lstrip()).startswith(SETUP)]
    return " && ".join(parts) + "\n" if parts else ""


def script(page: Path) -> str:
    """The page's bash blocks, in order, as one script."""
    return "".join(runnable(line) for block in FENCE.findall(page.read_text(encoding="utf-8"))
                   for line in logical_lines(block))


def fresh_clone(into: Path) -> None:
    """Copy what a fresh clone of the working tree would hold (tracked files and new ones git does not ignore;
    no calibrations) into `into`; outside a git checkout, the tree less LEFT_BEHIND."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                                capture_output=True, check=True).stdout.decode()
    except (OSError, subprocess.CalledProcessError):
        shutil.copytree(REPO, into, symlinks=True, ignore=shutil.ignore_patterns(*LEFT_BEHIND))
        return
    for name in filter(None, listed.split("\0")):
        source, target = REPO / name, into / name
        if name.endswith(".calibration.toml") or not (source.is_file() or source.is_symlink()):
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_symlink():              # chaoperform/_bundled/ links to the top-level folders
            target.symlink_to(os.readlink(source))
        else:
            shutil.copy2(source, target)


def test_conventions_are_applied_as_documented():
    block = 'chaoperform a && python -m pytest\ncat > f <<EOF\nx \\\ny\n    z\nEOF\n'
    block += 'python -m pip install -e . && b  # c\nMUJOCO_GL=egl A=1 python -m pytest tests/x.py -q\n'
    block += "chaoperform viewer  # doc-test: skip (needs a display)\n"
    assert [runnable(line) for line in logical_lines(block)] == [
        "chaoperform a\n", "cat > f <<EOF\n", "x \\\ny\n", "    z\n", "EOF\n", "b  # c\n", "", ""]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(REPO).as_posix())
def test_examples_run(page: Path, tmp_path: Path):
    commands = script(page)
    if not commands.strip():
        pytest.skip("no bash examples to run")
    checkout = tmp_path / "checkout"
    fresh_clone(checkout)
    env = {**os.environ, "CHAOPERFORM_HOME": str(tmp_path / "home"), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen(["bash", "-e", "-o", "pipefail", "-c", commands], cwd=checkout, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=600)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    assert proc.returncode == 0, f"{page.name}: an example failed\n{output[-4000:]}"
