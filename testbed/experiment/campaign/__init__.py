"""Campaigns: a TOML file of runs, executed locally or on Dask, resumable, with tidy metrics and a report.

Campaign file (stdlib ``tomllib``; every key is checked, every error is one line naming the file and
the key)::

    [campaign]
    name = "paper"                     # required, a non-empty string
    description = "..."                # optional

    [grid]                             # the cartesian product of these lists
    manoeuvres = ["spiral", "dlc"]     # required (testbed.experiment.config.MANOEUVRES)
    loadings = "all"                   # required: "all" (Table 1, in its order) or a list of names
    speeds_kmh = [40, 60, 80, 100]     # required, km/h
    sensors = ["ideal"]                # optional, default ["ideal"] (testbed.experiment.config.SENSOR_PROFILES)
    seeds = [0]                        # optional, default [0]

    [run]                              # optional: every other RunConfig field, for every run
    duration_s = "auto"                # or seconds; "auto": the whole manoeuvre + 2 s, at least 15 s
    dt_s = 0.001
    settle_s = 8.0
    estimators = ["kamnik2003", "static_ay", "roll_plane_kf"]
    output_rate_hz = 100.0
    estimator_rate_hz = 10.0
    run_timeout_s = "auto"             # wall-time limit of each run (s), not part of its configuration;
                                       # "auto": 60 s + 10 ms per physics step (spec.auto_run_timeout_s)
    [run.manoeuvre_params.spiral]      # per manoeuvre: goes to that manoeuvre's runs only
    yaw_rate_dps = 3.0

Instead of one ``[grid]`` a file may hold several ``[[grid]]`` tables; the campaign is the union of
their products, in file order (a run id may not appear twice). Runs are ordered manoeuvre, loading,
speed, sensors, seed, as in the paper's figures.

Sweeps (module ``sweeps``; campaigns/envelope.toml and campaigns/sweep_example.toml are examples)::

    [[loading]]                        # a custom loading, usable by name in grid.loadings (not in "all")
    name = "heavy_high"                # letters, digits, . _ + (it goes into run ids); not a built-in name
    mass_kg = 25000.0                  # trailer and payload together; checked by testbed.vehicle.params.Loading
    roll_inertia_kg_m2 = 28850.0
    r_x_m = 6.61                       # c.g. from point O: rearward, to the left, up
    r_y_m = 0.0
    r_z_m = 3.0

    [grid]                             # besides the lists above, parameter axes (each a list):
    manoeuvre_params.dlc.period_s = [8.0, 10.0]            # multiplies that manoeuvre's runs only
    sensor_params.radius_mismatch_sigma = [0.003, 0.01]       # testbed.scenario.sensors.SensorProfile fields
    vehicle_params.fifth_wheel_lash_deg = [0.0, 0.5, 1.5]     # truth-model settings (RunConfig.vehicle_params)
    estimator_options.static_ay.tau_s = [0.0, 0.5]            # constructor keywords (estimators.registry)
    estimator_options.kamnik2003.tuning.sd_ay_mps2 = [0.4]    # a dataclass argument's fields
    estimator_options."my_estimators:LowPassAy".tau_s = [0.2, 0.3]   # a plug-in: its spec, quoted

    [run]                              # one value for every run:
    sensor_params = { imu_latency_s = 0.02 }
    vehicle_params = { coupler_unlatched = true }             # the opt-in coupler fault
    estimator_options = { static_ay = { tau_s = 0.5 } }

    [monte_carlo]                      # N draws, each run through every listed manoeuvre and sensor profile
    runs = 300                         # the number of draws
    seed = 2026                        # the draws' own seed: the same file draws the same runs
    manoeuvres = ["dlc"]               # or "all"
    sensors = ["realistic"]            # optional, default ["ideal"]
    loading = "full"                   # optional base loading: r_x_m, and I_x / m to scale the roll inertia
    sensor_seeds = true                # optional: draw each run's seed (1-999,999); default seed 0
    mass_kg = { distribution = "uniform", low = 5470.0, high = 26561.0 }      # a number fixes it;
    r_z_m = { distribution = "normal", mean = 2.74, sd = 0.2, low = 2.44, high = 3.14 }  # normal: truncated
    r_y_m = 0.0                        # optional (default: the base loading's mass_kg, r_z_m, r_y_m)
    speed_kmh = { distribution = "uniform", low = 50.0, high = 100.0 }        # required

A campaign needs a ``[grid]`` (or ``[[grid]]``) or a ``[monte_carlo]`` or both. An axis of more than one
value appends its last key and the value to the run id (``dlc-full-080-period_s8``; ``.`` is
``p``, ``-`` is ``m``); a one-value axis sets every run and adds nothing. Draw ``i`` is the custom loading
``mc0007`` (run ids like ``dlc-mc0007-083p10-realistic-s41551``); each drawn quantity has its own random
stream (``numpy.random.SeedSequence(seed).spawn``: mass, r_z, r_y, speed, then the sensor seed), so changing
one distribution leaves the other draws as they were; draws are rounded to 1 kg, 1 mm and 0.1 km/h. Every
bound is checked before any draw. Two runs of one id but different configurations are refused, naming
both grids and the fields in which they differ. The custom loading's numbers, the sensor parameters and
the estimator options travel in the run's configuration (``RunConfig.loading_params``, ``sensor_params``,
``estimator_options``, ``tag``; left out when empty), so a run is reproducible from its JSON or its log
alone, and replay builds a log's estimators with its options.

Output folder ``DIR``::

    DIR/campaign.toml                  the campaign file as run (its sha256 is in every run's JSON)
    DIR/runs/<run_id>.mcap             the run's log (testbed.io.mcap_log.write_run_log)
    DIR/runs/<run_id>.llt.csv          truth and estimates of LLT_A / LLT_B at the estimator rate,
                                       read back by the report's time courses (small: ~150 rows)
    DIR/runs/<run_id>.json             status, config, summary, tidy metrics, git commit, versions,
                                       seeds; written LAST, so its presence means the run is complete
    DIR/metrics.csv                    every completed run's tidy metrics (testbed.experiment.metrics)
    DIR/campaign.json                  the campaign's outcome (runs, failures, rollovers): the same on every
                                       checkout that gets the same results
    DIR/campaign.run.json              what the last invocation did (skipped, simulated, wall time,
                                       provenance: git commit, versions); not committed (.gitignore)
    DIR/report.md, DIR/figures/*.png   testbed.report.campaign_report (unless ``report=False`` / ``--no-report``)

Every file is written to a temporary name in the same folder and moved into place with
``os.replace``, the JSON after the log and the CSV. Resume: a run whose JSON exists, says
``"status": "ok"``, whose config equals the campaign's and whose files verify (``store.run_check``:
an MCAP log reads back whole with ``testbed.io.reader.read_run_log`` with that config, a log of
another ``log_fn`` is not empty, the LLT CSV parses with its truth columns and has rows) is skipped;
any other run is simulated (again), with a one-line notice naming a file that did not verify,
including runs that failed before (their failure may have been fixed).

One campaign at a time per folder: ``run_campaign`` holds ``DIR/.campaign.lock`` (an ``flock`` on it, and
in it the owner's PID, host, start time and campaign sha256) from before it touches any file until it
ends (also on an error or Ctrl-C). A second campaign into a folder whose lock a live process holds (or a
process on another host) stops with one line (``CampaignLockError``) naming its PID and host; a lock
whose process is gone is taken over with a notice. The kernel's ``flock`` decides, so of two campaigns
racing for one (stale) lock exactly one wins. Before the lock, every output path, name and count is
checked (``--workers`` a positive integer, ``DIR`` a folder or creatable, run ids safe file names):
nothing is written for a campaign refused. With the lock held, the temporary files of crashed
predecessors (names containing ``TMP_TAG``, in ``DIR``, ``DIR/runs`` and ``DIR/figures``) are deleted
at the start, and again at the end. ``collect_metrics`` (and ``load_timecourses``, ``load_summaries``)
given the campaign's ``RunConfig``s skip, with a notice, a run JSON whose configuration is another
(another campaign's run of the same id); given bare run ids they read what is there.

A full disk (``ENOSPC``/``EDQUOT``, or the file-size limit's ``EFBIG``) stops the campaign with one line
(``DiskFullError``): the runs completed stay complete, the failing run is recorded failed when its JSON
still fits, and ``campaign.json`` records ``"stopped"`` when it fits; the next call resumes.

A run that raises is recorded with ``"status": "failed"`` and the error's first line, and the campaign
goes on. A rollover is an outcome (``"status": "ok"``, ``rolled_over`` true), not a failure.

A run past its wall-time limit (``[run] run_timeout_s``) is failed with "timed out after N s" (and
``"timed_out": true``), and the campaign goes on. In a local pool's worker a timer (``SIGALRM``) stops
the run at the limit; a run that does not stop (native code, the error swallowed) has its worker killed
by the campaign process at ``runner.hard_limit_s`` (the limit + 10 %, at least 2 s), and the runs that
the kill took along go to a fresh pool. On Dask no limit is enforced (a Dask worker cannot stop a running
task; the campaign says so in a notice). Ctrl-C and SIGTERM kill the local workers' runs in flight
(rerun by the next call) and remove the lock; a campaign process killed outright (``kill -9``) leaves
its workers to notice within 0.5 s and exit, and its lock to be taken over.

Execution is coded against ``concurrent.futures.Executor``: by default a ``ProcessPoolExecutor``
(``spawn``; workers reused across runs, each run with its own PyBullet client); with
``scheduler="tcp://HOST:PORT"`` a Dask ``Client(address).get_executor()`` (optional extra ``dask``).
The tasks write into ``DIR`` themselves, so on a multi-machine cluster ``DIR`` must be a shared
folder. Tasks are the top-level function ``execute_run(task: dict)``; run and log functions travel as
``"module:function"`` strings (or picklable callables), so workers import them themselves; so does the
report writer (``report_fn``, default ``testbed.report.campaign_report:write_report``), so that no module of
``testbed.experiment`` imports ``testbed.report``.

Modules: ``spec`` (the campaign file: ``Campaign``, ``parse_campaign``, ``load_campaign``), ``sweeps`` (custom
loadings, parameter axes, Monte Carlo draws), ``store`` (the
files of a campaign folder: ``run_status``, ``collect_metrics``, ``load_timecourses``, ``load_summaries``,
``timecourse_frame``, ``provenance``), ``executors`` (local spawn pool, Dask), ``runner`` (``execute_run``,
``run_campaign``), ``cli`` (``cli_campaign``). The public names are re-exported here; private helpers live
in (and are patched in) the module that uses them (e.g. ``runner._local_executor``).
"""

from testbed.experiment.campaign.cli import cli_campaign
from testbed.experiment.campaign.executors import worker_count
from testbed.experiment.campaign.runner import (
    DEFAULT_LOG_FN,
    DEFAULT_REPORT_FN,
    DEFAULT_RUN_FN,
    METRICS_CSV,
    WARNINGS_CSV,
    CampaignOutcome,
    DiskFullError,
    FunctionSpec,
    execute_run,
    run_campaign,
)
from testbed.experiment.campaign.spec import AUTO_DURATION, Campaign, auto_duration_s, load_campaign, parse_campaign
from testbed.experiment.campaign.store import (
    JSON_FORMAT,
    LOCK_NAME,
    RUNS_DIR,
    TMP_TAG,
    CampaignLockError,
    campaign_lock,
    collect_metrics,
    load_summaries,
    load_timecourses,
    provenance,
    run_check,
    run_status,
    timecourse_frame,
)

__all__ = [
    "Campaign",
    "CampaignOutcome",
    "load_campaign",
    "parse_campaign",
    "run_campaign",
    "execute_run",
    "run_status",
    "run_check",
    "campaign_lock",
    "CampaignLockError",
    "DiskFullError",
    "LOCK_NAME",
    "collect_metrics",
    "load_timecourses",
    "load_summaries",
    "timecourse_frame",
    "provenance",
    "cli_campaign",
    "auto_duration_s",
    "AUTO_DURATION",
    "DEFAULT_RUN_FN",
    "DEFAULT_LOG_FN",
    "DEFAULT_REPORT_FN",
    "FunctionSpec",
    "JSON_FORMAT",
    "METRICS_CSV",
    "RUNS_DIR",
    "TMP_TAG",
    "WARNINGS_CSV",
    "worker_count",
]
