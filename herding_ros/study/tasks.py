"""One run of the study: its identity (``Task``), its scenario, and its CSV row.

A task is fully described by its fields; its seed comes from (study seed, n, m,
run), so any run can be rebuilt alone.  Each process keeps one compiled
controller and integrator per problem size in ``COMPILED`` (the oracle reuses it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

from herding_ros.control.registry import make_policy
from herding_ros.sim.head_start import head_start
from herding_ros.sim.simulation import SheepIntegrator, simulate
from herding_ros.study.families import MODELS, random_scenario, run_seed, true_model
from herding_ros.study.results import COLUMNS


@dataclass(frozen=True)
class Task:
    """One run of the study, fully described by its fields."""

    scenario: str
    controller: str
    n_sheep: int
    n_dogs: int
    collision: bool
    run: int
    seed: int
    model: str = 'known'


def iter_tasks(
    sheep, dogs, runs, collisions, controllers, family, seed, models=('known',)
) -> Iterator[Task]:
    """All tasks in output order (controller, model, collision, sheep, dogs, run), one at a
    time.  A generator, so a study of any size never holds its task list in memory.
    """
    for c in controllers:
        for model in models:
            for col in collisions:
                for n in sheep:
                    for m in dogs:
                        for r in range(runs):
                            yield Task(family, c, n, m, col, r, run_seed(seed, n, m, r), model)


class CompiledCache:
    """Compiled objects per problem size, built on first use and kept for the process."""

    def __init__(self) -> None:
        self._items: dict = {}

    def get(self, key, build=None):
        if key not in self._items and build is not None:
            self._items[key] = build()
        return self._items.get(key)

    def integrator(self, scenario) -> SheepIntegrator:
        n, m = len(scenario.sheep), len(scenario.dogs)
        return self.get(('int', n, m), lambda: SheepIntegrator(scenario.model, n, m))

    def controller(self, scenario):
        """The scenario's HerdingController (None for kinds without a QP), per size."""
        key = (
            'ctrl',
            scenario.controller,
            len(scenario.sheep),
            len(scenario.dogs),
            scenario.collision,
            len(scenario.zones),
            len(scenario.pens),
            scenario.dog_max_speed,
            scenario.models_sheep_cap,
            scenario.separation_radius,
        )
        return self.get(key, scenario.build_controller)


COMPILED = CompiledCache()


def scenario_for(task: Task, config: dict):
    """The Scenario a task runs (rebuilt from its seed): the true flock.

    With ``model_error`` F > 0 the true sheep parameters are drawn around the
    config's nominal ones (``true_model``) from the run's seed alone, so every
    model variant of a run meets the same flock.
    """
    return believed_and_true(task, config)[1]


def believed_and_true(task: Task, config: dict):
    """(the spec the controller is built from, the Scenario simulated) of a task.

    ``known``: the controller is told the true model (and adapts only if the config
    says ``adaptive: true``); ``nominal``: it keeps the nominal one; ``adaptive``: it
    starts from the nominal one and learns.  Without model error all three start from
    the truth.
    """
    if task.model not in MODELS:
        raise ValueError(f'model must be one of {", ".join(MODELS)}, got {task.model!r}')
    nominal = random_scenario(
        task.scenario,
        task.n_sheep,
        task.n_dogs,
        task.seed,
        config,
        controller=task.controller,
        collision=task.collision,
    )
    error = float(config.get('model_error', 0.0))
    truth = true_model(nominal, error, task.seed) if error > 0 else nominal
    if task.model == 'known':  # adaptive only if the config asks for it
        return truth, truth
    return nominal.with_(
        adaptive=task.model == 'adaptive', collision_radius=truth.collision_radius
    ), truth


def simulate_task(task: Task, config: dict):
    """(scenario, trajectory, policy) of one task, reusing compiled objects per size."""
    belief, scenario = believed_and_true(task, config)
    policy = make_policy(belief, belief.sheep, belief.dogs, COMPILED.controller(belief))
    return scenario, simulate(scenario, policy, COMPILED.integrator(scenario)), policy


def run_task(task: Task, config: dict) -> dict:
    """One CSV row: the task's identity, its outcome and the dogs' head start."""
    try:
        scenario, traj, policy = simulate_task(task, config)
    except ValueError as exc:  # e.g. no admissible p1, p2 at this initial state
        row = {c: None for c in COLUMNS}
        row.update(vars(task), success=False, collided=False, error=str(exc))
        return row
    row = outcome_row(task, traj, policy)
    # The run's integrator, reused after the run: simulate() sets its model before each use.
    row['head_start'] = head_start(scenario, COMPILED.integrator(scenario))
    return row


def outcome_row(task: Task, traj, policy) -> dict:
    """The CSV row of a simulated task."""
    ctrl = getattr(policy, 'controller', None)
    row = dict(vars(task))
    row.update({k: traj.metrics[k] for k in COLUMNS if k in traj.metrics})
    row['p1'] = getattr(ctrl, 'p1', None)
    row['p2'] = getattr(ctrl, 'p2', None)
    return row
