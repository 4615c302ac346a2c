"""Every public definition of the pure modules documents each of its parameters (numpydoc).

The idiom of python-control's ``control/tests/docstrings_test.py``: walk each module, and for
every public function, class and public method defined there (not imported) look for a
docstring and for each parameter of its signature in the docstring's ``Parameters`` section.

A pure module is a ``.py`` file of a package under ``src/`` that is not a ``*_node.py``, not a
test and not ``setup.py``, and that imports no ``rclpy`` at module level (a function that
imports rclpy when called leaves its module pure: the module itself loads without ROS). The
modules are found by walking ``src/``, so a new module is covered without editing this file.

Rules:

- functions (decorated ones too: numba dispatchers, pytest fixtures), classes, methods, static
  and class methods and properties need a docstring;
- every parameter but ``self``/``cls`` is named in ``Parameters``; ``*args``/``**kwargs`` may be
  written with or without their stars;
- a class documents its ``__init__`` parameters in its own docstring (numpydoc) or in the
  ``__init__`` docstring; a dataclass documents its fields under ``Parameters`` or
  ``Attributes`` of the class docstring.

numpydoc is not a dependency of the workspace, so the sections are read here: a section is a
title line underlined by dashes, and its entries are the lines at the section's own indent
(``name : type`` or ``a, b : type``).
"""

import ast
import dataclasses
import importlib
import inspect
import pathlib
import re

import pytest

TOP = pathlib.Path(__file__).resolve().parents[1]
SRC = TOP / 'src'


_SECTION = re.compile(r'^(?P<indent>[ \t]*)(?P<title>[A-Z][A-Za-z ]*)\n(?P=indent)-{3,}[ \t]*$',
                      re.MULTILINE)
_ENTRY = re.compile(r'^(?P<names>\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::.*)?$')


def _imports_rclpy(tree):
    """Whether a module imports rclpy at module level (outside any function or class body).

    Parameters
    ----------
    tree : ast.Module
        The parsed module.

    Returns
    -------
    bool
        True when a statement of the module body (or of an ``if``/``try`` there) imports
        ``rclpy`` or one of its submodules.
    """
    stack = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import):
            if any(a.name == 'rclpy' or a.name.startswith('rclpy.') for a in node.names):
                return True
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0 and node.module and (
                    node.module == 'rclpy' or node.module.startswith('rclpy.')):
                return True
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            for field in ('body', 'orelse', 'finalbody', 'handlers'):
                stack.extend(getattr(node, field, []))
        elif isinstance(node, ast.ExceptHandler):
            stack.extend(node.body)
    return False


def pure_modules():
    """The dotted names of the pure modules of every package under ``src/``, sorted.

    Returns
    -------
    list of str
        Module names such as ``'formation_core.model'``.
    """
    names = []
    for setup in sorted(SRC.glob('*/setup.py')):
        pkg_root = setup.parent
        for init in sorted(pkg_root.glob('*/__init__.py')):
            pkg_dir = init.parent
            if pkg_dir.name == 'test':
                continue
            for path in sorted(pkg_dir.rglob('*.py')):
                rel = path.relative_to(pkg_root)
                if 'test' in rel.parts[:-1] or path.name.endswith('_node.py'):
                    continue
                if _imports_rclpy(ast.parse(path.read_text(), str(path))):
                    continue
                parts = list(rel.with_suffix('').parts)
                if parts[-1] == '__init__':
                    parts.pop()
                names.append('.'.join(parts))
    return sorted(names)


def sections(doc):
    """The entry names of each numpydoc section of a docstring.

    Parameters
    ----------
    doc : str or None
        A cleaned docstring (``inspect.getdoc``).

    Returns
    -------
    dict of str to set of str
        Section title (``'Parameters'``, ``'Attributes'``, ...) to the names its entries list,
        stars stripped (``*args`` is listed as ``args``).
    """
    if not doc:
        return {}
    found = {}
    heads = list(_SECTION.finditer(doc))
    for i, head in enumerate(heads):
        end = heads[i + 1].start() if i + 1 < len(heads) else len(doc)
        indent = head.group('indent')
        names = found.setdefault(head.group('title').strip(), set())
        for line in doc[head.end():end].splitlines():
            if not line.strip() or not line.startswith(indent):
                continue
            body = line[len(indent):]
            if body[:1].isspace():
                continue
            match = _ENTRY.match(body.rstrip())
            if match:
                names.update(n.strip().lstrip('*') for n in match.group('names').split(','))
    return found


def _missing_parameters(func, documented, skip_first):
    """The parameters of a callable that its docstring does not name.

    Parameters
    ----------
    func : callable
        The function (unbound, as found in a module or a class ``__dict__``).
    documented : set of str
        The names the docstring's ``Parameters`` section lists.
    skip_first : bool
        Leave the first parameter out (``self`` of a method, ``cls`` of a class method).

    Returns
    -------
    list of str
        The undocumented parameter names, ``*args``/``**kwargs`` with their stars.
    """
    try:
        params = list(inspect.signature(func).parameters.values())
    except (TypeError, ValueError):
        return []
    if skip_first and params:
        params = params[1:]
    missing = []
    for p in params:
        if p.name in ('self', 'cls') or p.name in documented:
            continue
        star = {inspect.Parameter.VAR_POSITIONAL: '*',
                inspect.Parameter.VAR_KEYWORD: '**'}.get(p.kind, '')
        missing.append(star + p.name)
    return missing


def _check_function(func, label, problems, skip_first=False):
    """Record the docstring problems of one function or method.

    Parameters
    ----------
    func : callable
        The function object.
    label : str
        ``module:qualname`` used in the report.
    problems : list of str
        Where the problems are appended.
    skip_first : bool
        Leave the first parameter out (methods and class methods).
    """
    doc = inspect.getdoc(func) if func.__doc__ else None
    if not doc:
        problems.append(f'{label}: no docstring')
        return
    missing = _missing_parameters(func, sections(doc).get('Parameters', set()), skip_first)
    if missing:
        problems.append(f'{label}: missing parameters {", ".join(missing)}')


def _check_class(cls, label, problems):
    """Record the docstring problems of a class, its constructor and its public methods.

    Parameters
    ----------
    cls : type
        The class.
    label : str
        ``module:qualname`` of the class.
    problems : list of str
        Where the problems are appended.
    """
    doc = cls.__doc__ if '__doc__' in cls.__dict__ else None
    doc = inspect.cleandoc(doc) if doc else None
    if not doc:
        problems.append(f'{label}: no docstring')
    found = sections(doc)
    if dataclasses.is_dataclass(cls):
        documented = found.get('Parameters', set()) | found.get('Attributes', set())
        fields = [f.name for f in dataclasses.fields(cls) if f.init or not f.name.startswith('_')]
        missing = [f for f in fields if f not in documented]
        if doc and missing:
            problems.append(f'{label}: missing fields {", ".join(missing)}')
    elif '__init__' in cls.__dict__ and inspect.isfunction(cls.__dict__['__init__']):
        init = cls.__dict__['__init__']
        init_doc = inspect.getdoc(init) if init.__doc__ else None
        documented = found.get('Parameters', set()) | sections(init_doc).get('Parameters', set())
        missing = _missing_parameters(init, documented, skip_first=True)
        if doc and missing:
            problems.append(f'{label}: missing parameters {", ".join(missing)}')
    for name, member in cls.__dict__.items():
        if name.startswith('_'):
            continue
        where = f'{label}.{name}'
        if isinstance(member, staticmethod):
            _check_function(member.__func__, where, problems)
        elif isinstance(member, classmethod):
            _check_function(member.__func__, where, problems, skip_first=True)
        elif isinstance(member, property):
            if not (member.__doc__ and member.__doc__.strip()):
                problems.append(f'{where}: no docstring')
        elif inspect.isfunction(member):
            _check_function(member, where, problems, skip_first=True)
        elif inspect.isclass(member) and member.__qualname__.startswith(cls.__qualname__ + '.'):
            _check_class(member, where, problems)


def problems_of(module_name):
    """Every docstring problem of one module, one line each.

    Parameters
    ----------
    module_name : str
        Dotted module name, importable in the workspace environment.

    Returns
    -------
    list of str
        Lines such as ``'pkg.mod:func: missing parameters x, y'``; empty when all is
        documented.
    """
    module = importlib.import_module(module_name)
    problems = []
    for name, obj in vars(module).items():
        if name.startswith('_') or getattr(obj, '__module__', None) != module.__name__:
            continue
        label = f'{module_name}:{name}'
        if inspect.isclass(obj):
            _check_class(obj, label, problems)
        elif inspect.isfunction(obj):
            _check_function(obj, label, problems)
        elif callable(obj):
            # a decorated function: a numba dispatcher (py_func), a pytest fixture or a
            # functools.wraps wrapper (__wrapped__)
            inner = getattr(obj, 'py_func', None) or inspect.unwrap(obj)
            if inspect.isfunction(inner):
                _check_function(inner, label, problems)
    return problems


MODULES = pure_modules()


def test_pure_modules_found():
    # the walk sees the packages' algorithm modules and leaves nodes and rclpy modules out
    assert 'formation_core.model' in MODULES
    assert 'spline_smoother.cnubs' in MODULES
    assert not any(m.endswith('_node') for m in MODULES)
    assert 'formation_core.ros' not in MODULES


def test_sections_reader():
    doc = inspect.cleandoc("""Summary.

        Parameters
        ----------
        a, b : float
            Two numbers, m.
        *args
            More.
        c
            Untyped.

        Returns
        -------
        d : float
            Not a parameter.
        """)
    found = sections(doc)
    assert found['Parameters'] == {'a', 'b', 'args', 'c'}
    assert found['Returns'] == {'d'}


def test_checker_reports_missing():
    def documented(x, y):
        """Add.

        Parameters
        ----------
        x : float
            A number.
        """

    def bare(x):
        pass

    problems = []
    _check_function(documented, 'm:documented', problems)
    _check_function(bare, 'm:bare', problems)
    assert problems == ['m:documented: missing parameters y', 'm:bare: no docstring']


@pytest.mark.parametrize('module_name', MODULES)
def test_docstrings(module_name):
    problems = problems_of(module_name)
    assert not problems, 'undocumented definitions:\n' + '\n'.join(problems)
