"""Runs for the paper tests: each scenario is run once per session on the monolithic
backend (the same src/ objects as the FMUs; tests/orchestration/test_cosim_vs_monolithic.py
proves the two backends give the same traces)."""

from __future__ import annotations

from pathlib import Path

from camt.orchestration.running.runner import plant_parameter_values, run_scenario
from camt.orchestration.scenario.language import load

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def single_upshift_yaml(name: str, t_release: float, t_speed: float, t_reinstate: float) -> str:
    """One 1→2 upshift at 200 N·m from 10 m/s, 1.6 s (the controlled experiments' form)."""
    return f"""
name: {name}
controller:
  parameters: {{t_release: {t_release}, t_speed: {t_speed}, t_reinstate: {t_reinstate}}}
simulation: {{step: 1.0e-4, stop_time: 1.6, coupling: gauss-seidel}}
initial: {{gear: 1, vehicle_speed: 10.0}}
driver:
  torque_demand: 200.0
  shifts: [{{at: 0.1, gear: 2}}]
record: {{interval: 1.0e-3}}
"""


class Runs:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self._cache: dict[str, object] = {}

    def file(self, stem: str):
        """(metrics, plant parameters) of scenarios/STEM.yaml, run once."""
        return self._run(SCENARIOS / f"{stem}.yaml")

    def upshift(self, t_release: float, t_speed: float, t_reinstate: float):
        name = f"up_{t_release}_{t_speed}_{t_reinstate}".replace(".", "p")
        path = self.tmp / f"{name}.yaml"
        path.write_text(single_upshift_yaml(name, t_release, t_speed, t_reinstate))
        return self._run(path)

    def _run(self, path: Path):
        key = str(path)
        if key not in self._cache:
            from camt.plant.ports import parameters_from_ports

            scenario = load(path)
            outcome = run_scenario(
                scenario, self.tmp / "out" / path.stem, "monolithic", quiet=True, plot=False
            )
            assert outcome.exit_code == 0, (outcome.result.error, outcome.failures)
            params = parameters_from_ports(plant_parameter_values(scenario))
            self._cache[key] = (outcome.metrics, params)
        return self._cache[key]
