"""Load an earlier version of the ORCA planner from git, beside the current one, for benchmarks.

``load(ref)`` extracts ``src/orca_planner/orca_planner`` at the git ``ref`` into
``build/bench_baseline/<ref>/orca_baseline`` (its imports renamed so that it does not shadow
``orca_planner``) and imports it. Its numba cache lives there too, so only the first run
compiles it.
"""

import importlib
import os
import re
import subprocess
import sys

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = 'src/orca_planner/orca_planner'


def load(ref, name='orca_baseline'):
    """The ``orca`` module of ``orca_planner`` at git ``ref`` (commit, tag or branch)."""
    commit = subprocess.run(['git', '-C', TOP, 'rev-parse', '--short=12', ref], check=True,
                            capture_output=True, text=True).stdout.strip()
    root = os.path.join(TOP, 'build', 'bench_baseline', commit)
    target = os.path.join(root, name)
    files = subprocess.run(['git', '-C', TOP, 'ls-tree', '--name-only', f'{commit}:{PACKAGE}'],
                           check=True, capture_output=True, text=True).stdout.split()
    os.makedirs(target, exist_ok=True)
    for file in files:
        if not file.endswith('.py') or file.endswith('_node.py'):
            continue
        text = subprocess.run(['git', '-C', TOP, 'show', f'{commit}:{PACKAGE}/{file}'],
                              check=True, capture_output=True, text=True).stdout
        text = re.sub(r'\borca_planner\b', name, text)
        path = os.path.join(target, file)
        if not os.path.exists(path) or open(path, encoding='utf-8').read() != text:
            with open(path, 'w', encoding='utf-8') as stream:
                stream.write(text)
    if root not in sys.path:
        sys.path.insert(0, root)
    return importlib.import_module(f'{name}.orca')
