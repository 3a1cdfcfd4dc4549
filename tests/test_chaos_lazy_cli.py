"""The CLI imports only the command it runs, and still lists every command with its help."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

from chaoperform import commands
from chaoperform.commands import COMMANDS


def test_the_table_names_every_command_module_and_each_loads():
    modules = {i.name for i in pkgutil.iter_modules(commands.__path__) if not i.name.startswith("_")}
    assert {module for module, _ in COMMANDS.values()} == modules
    for name in COMMANDS:
        run = subprocess.run([sys.executable, "-m", "chaoperform", name, "--help"], capture_output=True, text=True)
        assert run.returncode == 0 and f"usage: chaoperform {name}" in run.stdout, run.stderr


def test_help_lists_every_command_without_importing_them():
    probe = ("import sys; from chaoperform.cli import main\n"
             "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
             "print('LOADED', sorted(m for m in sys.modules if m.startswith('chaoperform.commands.')))")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    for name, (_, help_text) in COMMANDS.items():
        assert name in run.stdout and help_text.split()[0] in run.stdout
    assert "LOADED []" in run.stdout


def test_running_a_command_imports_only_that_one():
    probe = ("import sys; from chaoperform.cli import build_parser\n"
             "build_parser('analyze')\n"
             "print(sorted(m for m in sys.modules if m.startswith('chaoperform.commands.')))")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "['chaoperform.commands.analyze']"


def test_an_unknown_command_is_an_argparse_error():
    run = subprocess.run([sys.executable, "-m", "chaoperform", "varyy"], capture_output=True, text=True)
    assert run.returncode == 2 and "invalid choice: 'varyy'" in run.stderr


def test_vary_without_a_corpus_imports_neither_scipy_nor_the_corpus(tmp_path):
    """`vary` of a piece (no --corpus, no --bvh) stays clear of scipy, networkx and MuJoCo: a third of a second."""
    probe = ("import sys; from chaoperform.cli import main\n"
             f"main(['vary', 'shows/pieces/port_de_bras.poses.json', '--out', {str(tmp_path / 'v.json')!r}])\n"
             "print('HEAVY', sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'networkx', 'mujoco'}))")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert "HEAVY []" in run.stdout, run.stdout
