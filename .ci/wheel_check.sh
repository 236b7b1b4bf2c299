#!/usr/bin/env bash
# The wheel as a user gets it: `pip install .` (not editable) into a fresh venv, then every command
# run from a folder outside the checkout, so that package data and the pytest fixtures are found
# from site-packages and never from the repository.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/venv"
"$work/venv/bin/pip" install -q "$repo" pytest
cd "$work"
bin="$work/venv/bin"
"$bin/spherectl" params --preset prototype > /dev/null
"$bin/spherectl" params --preset roboball > /dev/null   # the URDF and logs are package data
"$bin/spherectl" design lqr lqr_cruise_imu --out "$work/lqr_imu" --no-verify   # [sensors]/[estimator] design
"$bin/python" -m spherectl --help > /dev/null
"$bin/spherectl" simulate nutation --out "$work/nutation" --no-animation --quiet
"$bin/spherectl" design lqr lqr_cruise --out "$work/lqr" --no-verify
"$bin/spherectl" report --quick --quiet --out "$work/report"
cat > "$work/test_wheel_fixture.py" <<'PY'
import numpy as np


def test_packaged_cruise_design_through_the_fixture(lqr_cruise_config, thesis_params):
    import spherectl as sc

    assert lqr_cruise_config.top_speed > 0
    schedule = sc.design_schedule(thesis_params, lqr_cruise_config)
    checks = schedule.stability()  # every grid speed and midpoint, frozen-speed closed loop
    assert len(checks) == 2 * len(schedule.designs) - 1
    assert all(c.stable for c in checks)
    assert max(c.max_abs_discrete for c in checks) < 1.0
    assert np.all(np.isfinite(schedule.designs[-1].K_discrete))
PY
"$bin/python" -m pytest -q -p no:cacheprovider "$work/test_wheel_fixture.py"
echo "wheel check: passed"
