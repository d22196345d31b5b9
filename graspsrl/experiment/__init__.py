"""The paper's result panels and the study rounds as experiments (``experiments/*.yaml``).

- :mod:`~graspsrl.experiment.spec`: an experiment's config, its models and cells;
- :mod:`~graspsrl.experiment.plan`: every cell's stage configs and content-keyed artifacts;
- :mod:`~graspsrl.experiment.costs`: the dry run's hours from ``experiments/costs.json``;
- :mod:`~graspsrl.experiment.run`: running the unfinished stages (process or Ray);
- :mod:`~graspsrl.experiment.report`: the panel's figure and its markdown table.
"""

from graspsrl.experiment.costs import plan_table, read_costs, record_cost
from graspsrl.experiment.plan import Plan, load_experiment
from graspsrl.experiment.report import report
from graspsrl.experiment.run import cell_states, run_experiment
from graspsrl.experiment.spec import BASELINE_MODELS, BASELINES, Cell, Experiment, Model

__all__ = [
    "BASELINES",
    "BASELINE_MODELS",
    "Cell",
    "Experiment",
    "Model",
    "Plan",
    "cell_states",
    "load_experiment",
    "plan_table",
    "read_costs",
    "record_cost",
    "report",
    "run_experiment",
]
