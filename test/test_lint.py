"""flake8 (the ament style: 99 columns, single quotes) over every Python file of the repo."""

import pathlib
import subprocess
import sys

TOP = pathlib.Path(__file__).resolve().parents[1]


def test_flake8_clean():
    targets = [p for p in ('src', 'test', 'bench', 'tools', 'sitl', 'conftest.py')
               if (TOP / p).exists()]
    result = subprocess.run([sys.executable, '-m', 'flake8', *targets], cwd=TOP,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f'flake8 found problems:\n{result.stdout}{result.stderr}'
