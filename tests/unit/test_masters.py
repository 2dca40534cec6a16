"""The table of masters: each name leads to its run function, and a missing one says why."""
import pytest

from wallmo.system import masters
from wallmo.system.masters import Master, run_function
from tests.optional import need


def test_each_master_of_the_table_has_its_run_function():
    from wallmo.system.masters.run import run_fmpy

    assert run_function("fmpy") is run_fmpy
    need("libcosimpy")
    from wallmo.system.masters.cosim_libcosim import run_libcosim

    assert run_function("libcosim") is run_libcosim


def test_an_unknown_master_and_one_not_installed_say_why(monkeypatch):
    with pytest.raises(ValueError, match=r"^master 'nope' is not one of fmpy, libcosim$"):
        run_function("nope")
    monkeypatch.setitem(masters.MASTERS, "other", Master("run", "run_fmpy", needs="no_such_package_for_wallmo"))
    with pytest.raises(ValueError, match=r"^master other needs the no_such_package_for_wallmo package "
                                         r"\(pip install no_such_package_for_wallmo\)$"):
        run_function("other")


def test_the_api_and_the_cli_offer_the_masters_of_the_table():
    import wallmo
    from wallmo.cli import parser

    assert wallmo.MASTERS == tuple(masters.MASTERS)
    run = parser()._subparsers._group_actions[0].choices["run"]
    master = next(a for a in run._actions if a.dest == "master")
    assert master.choices == list(masters.MASTERS)
