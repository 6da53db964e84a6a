"""``regiontrack study energy``: does region tracking save energy, and against which baseline?

    regiontrack study energy            # full study (about 270 runs; ~15 min on 2 shared cores)
    regiontrack study energy --quick    # reduced study for development (~50 runs)
    regiontrack study energy --report-only [--quick]   # re-render report and figures from the data

Plant: ``configs/cube_ocean.yaml`` and ``configs/pipe_ocean.yaml`` (the tuned paper tasks with an
unknown ocean current, relative-velocity damping and added mass, ODIN's 8 thrusters with
pseudo-inverse allocation, 60 N saturation and 0.1 s lag, box projection of theta_hat).

Controllers, all on that plant:
- ``region``: the paper's law (eq. 17, constant Kv), at region sizes b (the task's and b/3);
- ``scheduled``: the region law with region-scheduled damping Kv_in = q Kv and the blend layer
  inside or outside the boundary (SCHEDULES), blend width one third of the smallest world-frame
  half-width of each region over the run (docs/energy_aware.md);
- ``point``: adaptive (Slotine-Li) point tracking with the region's far-field gradient;
- ``pd``: PD + g with the point tracker's far-field gains;
- ``smc`` / ``stsmc``: boundary-layer and super-twisting sliding mode on the point tracker's
  sliding surface with the nominal equivalent control (gains in SLIDING_MODE).

Currents: speed U in a seeded horizontal direction plus Gauss-Markov fluctuation (std 0.25 U per
horizontal axis, T = 30 s), several seeds per U > 0.  Metrics over the steady window t >= 20 s and
the whole run: the thruster-power proxy integral of sum_j |f_j|^1.5, the integral of sum_i |tau_i|,
time outside the region of size b (by more than 1 cm / 0.01 rad), the maximum excursion past its
boundary.  Savings are paired by seed (same current realisation).  The Pareto front is taken
over (energy, time outside, max excursion), all minimised, per task, U and b.

Outputs (``--out``, default benchmarks/results of the source tree): energy.csv (one row per run and
window), energy_summary.json (the aggregates the report is rendered from), energy.md (rendered from
templates/energy.md.j2), energy_pareto.png, energy_savings.png.  ``--quick`` writes energy_quick.*.

Modules: :mod:`.plan` (tasks, controllers, their configs, the runs), :mod:`.runs` (one run's numbers,
alone or as the sweep engine's ``energy`` reducer), :mod:`.summary` (CSV rows and aggregates),
:mod:`.figures`, :mod:`.cli` (the command and the report, rendered from templates/energy.md.j2).

The study is a client of the sweep engine (:mod:`regiontrack.sweep`): :func:`plan_jobs` lists the
runs, :func:`job_sweep` turns a task's runs into one sweep (a ``zip`` over the config blocks the
runs change, and the ``energy`` reducer :func:`sweep_metrics`, which computes the study's columns
on the workers), and ``rt.run_sweep`` runs it, each task into ``--sweep-dir``/<task> (Parquet rows,
``--resume`` after an interruption).  :func:`rows_from_frame` reads the study's two rows per run
(windows) back from the sweep's rows; :func:`run_job` is the same run alone, without the engine.
"""

from .cli import StudyError, build_parser, main, render_report, task_paths
from .figures import figure_pareto, figure_savings
from .plan import (
                   CONTROLLERS,
                   FULL,
                   LABELS,
                   POINT_LIKE,
                   QUICK,
                   QUICK_SCHEDULES,
                   ROOT,
                   SCHEDULES,
                   SLIDING_MODE,
                   STEADY_FROM,
                   STEP_CHECK,
                   TASKS,
                   WIDTH_FRACTION,
                   Job,
                   Plan,
                   load_base,
                   plan_jobs,
                   run_config,
                   schedule_widths,
                   variant_label,
)
from .runs import WINDOWS, job_sweep, rows_from_frame, run_job, run_on_engine, sweep_metrics, window_metrics
from .summary import (
                   answer,
                   mean_std,
                   pareto_mask,
                   read_csv,
                   runs_of,
                   select,
                   sliding_mode_table,
                   step_check_summary,
                   summarise,
                   variants,
                   write_csv,
                   write_summary_json,
)

__all__ = ["CONTROLLERS", "FULL", "LABELS", "POINT_LIKE", "QUICK", "QUICK_SCHEDULES", "ROOT", "SCHEDULES",
           "SLIDING_MODE", "STEADY_FROM", "STEP_CHECK", "TASKS", "WIDTH_FRACTION", "WINDOWS", "Job", "Plan",
           "StudyError", "answer", "build_parser", "figure_pareto", "figure_savings", "job_sweep", "load_base",
           "main", "mean_std", "pareto_mask", "plan_jobs", "read_csv", "render_report", "rows_from_frame",
           "run_config", "run_job", "run_on_engine", "runs_of", "schedule_widths", "select", "sliding_mode_table",
           "step_check_summary", "summarise", "sweep_metrics", "task_paths", "variant_label", "variants",
           "window_metrics", "write_csv", "write_summary_json"]
