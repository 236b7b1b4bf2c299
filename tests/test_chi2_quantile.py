"""chi2_quantile (the filters' gates and the NEES/NIS bounds without scipy.stats) against scipy.stats."""

import subprocess
import sys

import numpy as np
import pytest
import scipy.stats

from spherectl.estimation.filters import chi2_quantile


@pytest.mark.parametrize("df", [1, 2, 3, 8, 13, 80, 130, 1300, 2600])
def test_chi2_quantile_is_scipy_stats_bit_for_bit(df):
    q = np.array([1e-6, 0.025, 0.5, 0.95, 0.975, 0.999, 0.9999])
    ours = chi2_quantile(q, df)
    assert np.array_equal(ours, scipy.stats.chi2.ppf(q, df))
    assert isinstance(chi2_quantile(0.999, df), float) and chi2_quantile(0.999, df) == scipy.stats.chi2.ppf(0.999, df)


def test_chi2_quantile_known_values():
    # closed forms: 2 degrees of freedom is the exponential with mean 2, -2 ln(1 - q)
    for q in (0.1, 0.5, 0.9, 0.999):
        assert chi2_quantile(q, 2) == pytest.approx(-2.0 * np.log1p(-q), rel=1e-13)
    # 1 degree of freedom: the square of the normal quantile, 1.959964^2 at 0.95
    assert chi2_quantile(0.95, 1) == pytest.approx(1.959963984540054 ** 2, rel=1e-12)


def test_output_feedback_does_not_import_scipy_stats():
    code = ("import sys, spherectl.control.output_feedback, spherectl.estimation.filters; "
            "print('scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
