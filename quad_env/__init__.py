"""QuadFLC: the quadrotor of Medjghou, Slimane and Chafaa (Eq. 13) as a fast, tested core and a
Gymnasium environment (``gym.make("QuadFLC-v0")``)."""

from quad_env._numba_cache import keyed_cache_dir
from quad_env.params import PhysicalParams, QuadParams

with keyed_cache_dir():  # the compiled core, cached by a hash of its sources
    from quad_env import cascade, core, dynamics, task_kernel, vecmath  # noqa: F401
from quad_env.scenarios import PAPER_SCENARIOS, ParamRandomization, Scenario, TaskDistribution, get_scenario
from quad_env.simulate import FlightLog, compute_metrics, simulate

__version__ = "0.1.0"

__all__ = [
    "PAPER_SCENARIOS",
    "FlightLog",
    "ParamRandomization",
    "PhysicalParams",
    "QuadParams",
    "Scenario",
    "TaskDistribution",
    "compute_metrics",
    "get_scenario",
    "simulate",
]

from quad_env.envs.registration import register_envs as _register_envs  # noqa: E402

_register_envs()
