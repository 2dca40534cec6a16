"""fmu_build.stdlib_cut: the standard library modules a bundle's imports reach, the one cut
both portable runtimes make (and the Linux runtime's view of the build's library)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from wallmo.system.fmu_build import runtime_linux_stdlib
from wallmo.system.fmu_build.stdlib_cut import LEFT_OUT, Module, bundle_modules, imported_modules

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
    "random": (b"def _test_generator():\n    import statistics\ndef _test():\n    _test_generator()\n"
               b"if __name__ == '__main__':\n    _test()\n"),
    "statistics": b"",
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


def test_what_only_the_main_block_runs_through_other_private_functions_is_left_out():
    """random's ``__main__`` block calls _test, which alone calls _test_generator."""
    assert cut(b"import random\n") == {"random"}


def test_names_the_library_does_not_have_are_not_followed():
    """The bundle's own modules and third-party names are none of the library's."""
    assert cut(b"import numpy\nfrom . import sibling\nimport os.path\n") == {"os", "ntpath", "posixpath"}


#: A small library with the bundle's real imports' shape: an optional extension module that is
#: kept, modules left out on purpose (LEFT_OUT), and the whole encodings package.
BUNDLE_LIBRARY = {
    "uuid": Module(b"try:\n    import _uuid\nexcept ImportError:\n    _uuid = None\n", False),
    "_uuid": Module(None, False),
    "xml": Module(b"", True), "xml.dom": Module(b"", True),
    "xml.dom.minidom": Module(b"import xml.dom.xmlbuilder\n", False),
    "xml.dom.xmlbuilder": Module(b"def open_url():\n    import urllib.request\n", False),
    "urllib": Module(b"", True), "urllib.request": Module(b"import http.client\n", False),
    "http": Module(b"", True), "http.client": Module(b"", False),
    "encodings": Module(b"", True), "encodings.cp1252": Module(b"import codecs\n", False),
    "encodings.idna": Module(b"import unicodedata\n", False),
    "codecs": Module(b"", False), "unicodedata": Module(None, False),
    "unittest": Module(b"", True),
}


def test_the_bundle_takes_optional_imports_and_whole_encodings_but_not_what_is_left_out():
    """The real bundle (slaves, helpers, core, pythonfmu) against BUNDLE_LIBRARY: pythonfmu's
    ``from uuid import uuid1`` brings _uuid; minidom's function-level import of
    urllib.request stops there (LEFT_OUT, so http.client is not followed); every codec is in,
    but not unicodedata; nothing imports unittest."""
    assert {"urllib.request", "unicodedata"} <= set(LEFT_OUT)
    assert bundle_modules(BUNDLE_LIBRARY) == {
        "uuid", "_uuid", "xml", "xml.dom", "xml.dom.minidom", "xml.dom.xmlbuilder", "urllib",
        "encodings", "encodings.cp1252", "encodings.idna", "codecs"}


#: Run in a fresh ``python -I -S`` (as the bundled runtime starts): import pythonfmu as the FMU
#: does (its package, whose __init__ imports the builder too, and fmi2slave); print the files
#: of the modules then loaded.
_LOADED = """
import json, sys
sys.path.insert(0, sys.argv[1])
import pythonfmu, pythonfmu.fmi2slave
print(json.dumps({k: getattr(m, "__file__", None) for k, m in sys.modules.items()}))
"""


@pytest.mark.skipif(sys.platform != "linux", reason="the Linux runtime's library")
def test_the_linux_cut_has_every_standard_module_that_importing_pythonfmu_loads():
    """What a real import loads from the build's standard library is in the cut computed from
    the sources, and the cut's extension modules need nothing the runtime does not carry."""
    import pythonfmu

    site = str(Path(pythonfmu.__file__).resolve().parent.parent)
    out = subprocess.run([sys.executable, "-I", "-S", "-c", _LOADED, site], capture_output=True, text=True,
                         check=True).stdout
    stdlib = runtime_linux_stdlib.stdlib_dir()
    loaded = {name: Path(file).resolve() for name, file in json.loads(out).items()
              if file and Path(file).resolve().is_relative_to(stdlib) and "site-packages" not in file}
    cut = runtime_linux_stdlib.stdlib_cut()
    assert {"json", "uuid", "_uuid", "xml.dom.minidom", "zipfile"} <= set(loaded)
    # by file: CPython's frozen modules load under other names (_frozen_importlib is
    # importlib/_bootstrap.py; zipimport is frozen only); the LEFT_OUT ones shutil and zipfile
    # import guarded (_bz2, _lzma) load here but are not needed
    needed = {file for name, file in loaded.items() if name not in LEFT_OUT and name != "zipimport"}
    assert needed <= {file.resolve() for file in (*cut.modules.values(), *cut.extensions.values())}
    assert not set(LEFT_OUT) & (set(cut.modules) | set(cut.extensions))
    for file in cut.extensions.values():
        assert set(runtime_linux_stdlib.needed_libraries(file)) <= (runtime_linux_stdlib.GLIBC_LIBRARIES
                                                                     | runtime_linux_stdlib.ALLOWED_LIBRARIES)
