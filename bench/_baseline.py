"""Load an earlier version of a package from git, beside the current one, for benchmarks.

``load(ref)`` extracts ``src/orca_planner/orca_planner`` at the git ``ref`` into
``build/bench_baseline/<ref>/orca_baseline`` (its imports renamed so that it does not shadow
``orca_planner``) and imports it. Its numba cache lives there too, so only the first run
compiles it. ``extract(ref, package, name)`` does the same for another package's modules
(only its imports renamed) and returns the directory to put on ``sys.path``.
"""

import importlib
import os
import re
import subprocess
import sys

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = 'src/orca_planner/orca_planner'


def extract(ref, package, name, pattern=None):
    """Write the ``.py`` modules (not ``*_node.py`` when ``pattern`` is None) of the package
    directory ``package`` (e.g. ``src/mavlink_bridge/mavlink_bridge``) at git ``ref`` into
    ``build/bench_baseline/<commit>/<name>``; ``pattern`` (a regular expression) is what is
    renamed to ``name`` (default: every whole word equal to the package's name, and the
    node modules are left out). Returns the directory that holds ``name``."""
    commit = subprocess.run(['git', '-C', TOP, 'rev-parse', '--short=12', ref], check=True,
                            capture_output=True, text=True).stdout.strip()
    root = os.path.join(TOP, 'build', 'bench_baseline', commit)
    target = os.path.join(root, name)
    files = subprocess.run(['git', '-C', TOP, 'ls-tree', '--name-only', f'{commit}:{package}'],
                           check=True, capture_output=True, text=True).stdout.split()
    os.makedirs(target, exist_ok=True)
    old = os.path.basename(package)
    for file in files:
        if not file.endswith('.py') or (pattern is None and file.endswith('_node.py')):
            continue
        text = subprocess.run(['git', '-C', TOP, 'show', f'{commit}:{package}/{file}'],
                              check=True, capture_output=True, text=True).stdout
        text = re.sub(pattern or rf'\b{old}\b', name, text)
        path = os.path.join(target, file)
        if not os.path.exists(path) or open(path, encoding='utf-8').read() != text:
            with open(path, 'w', encoding='utf-8') as stream:
                stream.write(text)
    return root


def load(ref, name='orca_baseline'):
    """The ``orca`` module of ``orca_planner`` at git ``ref`` (commit, tag or branch)."""
    root = extract(ref, PACKAGE, name)
    if root not in sys.path:
        sys.path.insert(0, root)
    return importlib.import_module(f'{name}.orca')
