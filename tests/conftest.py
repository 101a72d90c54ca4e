import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

CHECK_Q0 = (1.0, 2.0, math.pi / 2)


@pytest.fixture(scope="session")
def check_run():
    """The SPEC §11 check run: AFSMC, Table 5.2, eight from [1, 2, pi/2], T = 5 s, dt = 1 ms."""
    from twmr_core import Scenario, simulate

    return simulate("afsmc", None, Scenario("eight", CHECK_Q0, T=5.0, dt=1e-3))
