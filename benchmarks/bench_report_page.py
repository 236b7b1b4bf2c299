"""Issue 18's added report work against the stage it sits in, in one process (ratios, not times).

    python benchmarks/bench_report_page.py

Times, on the thesis parameters: (1) the report's MPC stage without the limit scenarios (the
six verification scenarios, as before issue 18), (2) the limit scenarios it now adds
(``compare_on_limits``: the MPC and the saturated LQR in three scenarios) and (3) three 3D replays
(``replay_figure``). Prints each and the ratios to (1), with the load average before and after.
"""

from __future__ import annotations

import os
import time

import spherectl as sc
from spherectl.control.mpc.design import LIMIT_SCENARIOS, compare_on_limits, design_mpc, load_mpc_config
from spherectl.report import DEFAULT_MPC_DESIGN, ReportSettings
from spherectl.report import stages as st
from spherectl.simulation.replay import replay_figure
from spherectl.simulation.scenarios import run_scenario


class _Quiet:
    def total(self, n):
        pass

    def step(self, text=""):
        pass


def main() -> None:
    load0 = os.getloadavg()
    params = sc.preset("thesis")
    t = time.perf_counter()
    st.mpc_stage(params, ReportSettings(limit_scenarios=False), _Quiet())
    stage = time.perf_counter() - t
    config = load_mpc_config(DEFAULT_MPC_DESIGN)
    schedule, mpc = design_mpc(params, config)
    t = time.perf_counter()
    compare_on_limits(mpc, schedule, params, config.limits, LIMIT_SCENARIOS)
    limits = time.perf_counter() - t
    traj = run_scenario("nutation", params).trajectory
    t = time.perf_counter()
    for _ in range(3):
        replay_figure(traj, max_frames=100)
    replays = time.perf_counter() - t
    print(f"load average before {load0[0]:.2f}, after {os.getloadavg()[0]:.2f}")
    print(f"MPC stage without limit scenarios {stage:.1f} s; limit scenarios {limits:.1f} s "
          f"(ratio {limits / stage:.3f}); three replays {replays:.2f} s (ratio to the MPC stage {replays / stage:.4f})")


if __name__ == "__main__":
    main()
