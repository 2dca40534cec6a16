"""fmu_build.stdlib_cut: the standard library modules a bundle's imports reach."""
from __future__ import annotations

from wallmo.system.fmu_build.stdlib_cut import Module, imported_modules

#: A small library: name -> source (None: an extension module).
LIBRARY = {
    "os": b"import ntpath\nimport posixpath\n",
    "ntpath": b"", "posixpath": b"",
    "json": b"from .decoder import JSONDecoder\n",
    "json.decoder": (b"import re\n"
                     b"try:\n    from _json import scanstring\nexcept ImportError:\n    scanstring = None\n"),
    "re": b"def compile():\n    import functools\n",
    "functools": b"",
    "_json": None,
    "heapq": b"def _test():\n    import doctest\nif __name__ == '__main__':\n    import unittest\n    _test()\n",
    "doctest": b"import pdb\n", "pdb": b"", "unittest": b"",
    "xml": b"", "xml.dom": b"", "xml.dom.minidom": b"import copy\n", "copy": b"",
    "pickle": (b"def _test():\n    import doctest\ndef dumps():\n    return _test\n"
               b"if __name__ == '__main__':\n    _test()\n"),
}
PACKAGES = {"json", "xml", "xml.dom"}


def find(name: str) -> Module | None:
    if name not in LIBRARY:
        return None
    return Module(LIBRARY[name], name in PACKAGES)


def cut(*sources: bytes) -> set[str]:
    return imported_modules([(f"bundle{i}", Module(s, False)) for i, s in enumerate(sources)], find)


def test_imports_are_followed_through_the_library_and_into_functions_and_optional_ones():
    """Every platform's branch, an import inside a function, a relative import in a package,
    and an optional one (try/except ImportError) are all followed."""
    assert cut(b"import os\nimport json\n") == {"os", "ntpath", "posixpath", "json", "json.decoder", "re",
                                                 "functools", "_json"}


def test_from_a_package_import_a_submodule_takes_it_and_its_parents():
    assert cut(b"from xml.dom import minidom\n") == {"xml", "xml.dom", "xml.dom.minidom", "copy"}


def test_what_only_the_main_block_runs_is_left_out():
    """heapq's ``__main__`` block and the private _test it calls; pickle's _test is kept, as
    dumps names it outside that block."""
    assert cut(b"import heapq\n") == {"heapq"}
    assert cut(b"import pickle\n") == {"pickle", "doctest", "pdb"}


def test_names_the_library_does_not_have_are_not_followed():
    """The bundle's own modules and third-party names are none of the library's."""
    assert cut(b"import numpy\nfrom . import sibling\nimport os.path\n") == {"os", "ntpath", "posixpath"}
