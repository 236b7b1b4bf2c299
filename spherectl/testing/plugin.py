"""The spherectl pytest plugin: fixtures for the parameter presets and the cruise LQR design.

Registered as the ``pytest11`` entry point ``spherectl`` (``pyproject.toml``), so that in any
project with spherectl installed a test can simply ask for them::

    from spherectl.testing import assert_onset_between

    def test_nutation_onset(thesis_params):
        assert_onset_between(thesis_params, 0.05, 0.1, "locked")

Fixtures (session scope; every value is immutable):

``thesis_params``      :func:`spherectl.preset` ``("thesis")`` (appendix C);
``prototype_params``   :func:`spherectl.preset` ``("prototype")`` (chapter 3.2);
``lqr_cruise_config``  the :class:`~spherectl.control.lqr_config.LqrConfig` of ``controllers/lqr_cruise.toml``.

The control layer is imported only when ``lqr_cruise_config`` is used, so the plugin costs
little in test runs that do not use it.
"""

from __future__ import annotations

import pytest

from .. import control
from ..data import builtin_path
from ..model.params import preset

__all__ = ["thesis_params", "prototype_params", "lqr_cruise_config"]


@pytest.fixture(scope="session")
def thesis_params():
    """The thesis parameter set (appendix C) as a :class:`~spherectl.model.params.RobotParams`."""
    return preset("thesis")


@pytest.fixture(scope="session")
def prototype_params():
    """The prototype of thesis chapter 3.2 as a :class:`~spherectl.model.params.RobotParams`."""
    return preset("prototype")


@pytest.fixture(scope="session")
def lqr_cruise_config():
    """The built-in cruise LQR design ``lqr_cruise`` (``controllers/lqr_cruise.toml``) as a
    :class:`~spherectl.control.lqr_config.LqrConfig`, read from the installed package's data."""
    return control.load_lqr_config(builtin_path("controllers", "lqr_cruise"))
