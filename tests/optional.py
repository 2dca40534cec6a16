"""The optional packages some tests need, and why a test that needs one may skip.

wallmo itself runs without them: the study integrates the time-optimal bound on its own, and
the libcosim master says what to install.  The test extra (``pip install -e ".[test]"``, which
``.ci/run`` uses) installs both, so these tests skip only where someone runs the suite without it.
"""
import pytest

#: Package -> what a test of it checks (the reason it gives when it skips).
WHY = {
    "toppra": "toppra is optional (wallmo study integrates the bound itself): this test cross-checks "
              "against it; the test extra installs it",
    "libcosimpy": "libcosimpy is optional (the libcosim master says to install it): this test runs that "
                  "master; the test extra installs it",
}


def need(package: str):
    """Import ``package``, or skip the test saying why it is optional (WHY)."""
    return pytest.importorskip(package, reason=f"{package} is not installed: {WHY[package]}")
