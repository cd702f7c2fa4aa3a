"""Speed and memory of the lumped model. Prints a table; asserts nothing.

    .venv/bin/python bench/bench_model.py [--sets 10000] [--baseline-sets 3] [--before REV]
        [--cold-jit] [--smoke] [--json] [--record AREA]

Measured, all in this one run (the machine is shared and noisy, so compare ratios):
1. JIT: the first `Simulator.run` in this process (numba loading its on-disk cache, or compiling
   when there is none); with --cold-jit also a fresh process with an empty NUMBA_CACHE_DIR
   (compile from scratch) and a second one reusing that cache (cache load).
2. One lap at dt = 10 ms, one parameter set, `Simulator.run('pid')` (compiled, after the first
   call): the median of repeats, whole call (feed-forward series, kernel, metrics) and kernel only.
3. Monte Carlo: N sets (default 10,000, paper-like box) over one lap at dt = 10 ms through
   `montecarlo.run_gain_sets` (what `thermal-mgmt montecarlo` runs: chunks of 2048 sets, numba
   parallel across the sets, metrics accumulated, no series kept); then, alternately in this
   process, `kernel.run_sets` and the yardstick (`reference_loop`: a plain numba loop of the
   power law and exponential per set and step, sets innermost), best wall and process CPU, the
   ratio to the plain loop and the largest difference of the lap mean; then the whole
   `thermal-mgmt montecarlo --samples N --laps 1` in fresh processes (start-up, sampling,
   compute, CSV, six figures), best of two, with its CPU and `elapsed_s`; with --before REV
   also that revision's (exported by `git archive`: an earlier kernel is compared as the tree it
   was, never rebuilt here), alternating with this tree; and, in the same
   loop, the command's floor: a fresh process that only imports numpy and numba, loads the
   cached kernel and computes the sets (no parser, files or figures).
4. Baseline, the obvious alternative: per set, `scipy.integrate.solve_ivp` (RK45, default
   tolerances) of the same closed loop: the lumped-head ODE with the exact water-heating closed
   form and the pump's first-order lag as a 2-state ODE, integrated over each 10 ms control step
   with the command, <alpha_c> and T_mod held; the same discrete-time PID (`model.pid.pid_step`,
   pure Python) computes the command at every step from the sampled temperature. So: solve_ivp per
   control step, controller outside the RHS. Timed on a few full-lap sets and scaled to N; the
   sets' metrics are compared with the compiled kernel's.
5. Peak memory: ru_maxrss of this process before and after the Monte Carlo (Linux: KiB), and the
   tracemalloc peak of Python/numpy allocations during it.
6. CLI start-up: wall time of `thermal-mgmt --help` and `thermal-mgmt simulate --help` in fresh
   processes (median of 3), and which heavy packages building the parser imports (none should).
"""
import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc

import _common
import numpy as np
from numba import njit, prange

from thermal_mgmt.model import kernel

ROOT = str(_common.REPO)

TARGET_K = 407.0
DT_S = 0.01

_COLD = """
import time; t = time.perf_counter()
from thermal_mgmt import paths
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.simulate import Simulator
sim = Simulator(load_config(paths.default_config_path()), load_lap(paths.default_lap_path()),
                dt_s=0.01, laps=1)
t1 = time.perf_counter(); sim.run('pid', 407.0)
sim.run_sets('pid', [[-1.4, -0.05, -1.0, 0.05, 0, 0.3]], 407.0)
print(time.perf_counter() - t1)
"""


_HEAVY = ('numba', 'scipy', 'matplotlib', 'rclpy', 'foxglove', 'mcap')
_PARSER_MODULES = f"""
import sys
from thermal_mgmt.cli import build_parser
build_parser()
print(' '.join(name for name in {_HEAVY!r} if name in sys.modules))
"""


def cold_jit():
    """(compile from scratch s, cache load s) in fresh processes with a private numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=ROOT)
        times = []
        for _ in range(2):
            out = subprocess.run([sys.executable, '-c', _COLD], env=env, capture_output=True,
                                 text=True, check=True)
            times.append(float(out.stdout.strip().splitlines()[-1]))
        return times


@njit(parallel=True, error_model='numpy')
def reference_loop(kp, ki, kd, alpha_c, act, target, dt, eng, pmp, state0, decay):
    """The yardstick: a plain loop with the model's power law and exponential per set and
    step, sets innermost (256 per task) so that it vectorises; PID on the measurement, pump lag,
    exact exponential plant step. Returns the lap mean temperature of every set."""
    capacity, chi, reference_htc, reference_flow, exponent = eng[0], eng[1], eng[2], eng[3], eng[4]
    inlet, low, high = eng[7], pmp[1], pmp[2]
    n_sets = kp.size
    out = np.empty(n_sets)
    for chunk in prange((n_sets + 255) // 256):
        first = chunk * 256
        size = min(256, n_sets - first)
        temperature = np.full(size, state0[0])
        previous = np.full(size, state0[0])
        flow = np.full(size, state0[1])
        integral = np.full(size, state0[1])
        total = np.zeros(size)
        for k in range(alpha_c.size):
            gas = chi * alpha_c[k]
            for b in range(size):
                error = target[k] - temperature[b]
                integral[b] += ki[first + b] * error * dt
                command = (kp[first + b] * error + integral[b]
                           + kd[first + b] * (previous[b] - temperature[b]) / dt)
                command = min(max(command, low), high)
                flow[b] = command + (flow[b] - command) * decay
                water = reference_htc * (flow[b] / reference_flow) ** exponent
                conductance = gas + water
                steady = (gas * act[k] + water * inlet) / conductance
                previous[b] = temperature[b]
                total[b] += temperature[b]
                temperature[b] = steady + (temperature[b] - steady) * math.exp(
                    -conductance * (dt / capacity))
        for b in range(size):
            out[first + b] = total[b] / alpha_c.size
    return out


def whole_command(root, sets, laps):
    """`thermal-mgmt montecarlo` of the tree at `root` in a fresh process: (wall, CPU, elapsed_s).

    CPU is user + system of the process and its children (the figure processes).
    """
    with tempfile.TemporaryDirectory() as out:
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall = time.perf_counter()
        proc = subprocess.run([sys.executable, '-m', 'thermal_mgmt.cli', 'montecarlo',
                               '--samples', str(sets), '--laps', str(laps), '--target',
                               str(TARGET_K), '--out', os.path.join(out, 'mc'), '--json'],
                              capture_output=True, text=True, check=True, cwd=root,
                              env=dict(os.environ, PYTHONPATH=root))
        wall = time.perf_counter() - wall
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - children.ru_utime + after.ru_stime - children.ru_stime
    return wall, cpu, json.loads(proc.stdout)['elapsed_s']


# The floor of the whole command: a fresh process that imports numpy and numba, loads the cached
# kernel and computes the same sets (the command's start, sampling and compute; no parser, files
# or figures), and ends as the command does (cli.console: gc.freeze before exit).
_FLOOR = """
import gc, sys
from thermal_mgmt import paths
from thermal_mgmt.studies import montecarlo
from thermal_mgmt.model.lap import load_lap
from thermal_mgmt.model.params import load_config
from thermal_mgmt.model.simulate import Simulator
sim = Simulator(load_config(paths.default_config_path()), load_lap(paths.default_lap_path()),
                dt_s=0.01, laps=int(sys.argv[2]))
gains = montecarlo.sample_gains(int(sys.argv[1]), 0, montecarlo.DEFAULT_RANGES, 'sobol')
montecarlo.run_gain_sets(sim, 'pid', gains, float(sys.argv[3]))
gc.freeze()
"""


def floor_command(root, sets, laps):
    """The floor process above for the tree at `root`: (wall, CPU) from start to exit."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = time.perf_counter()
    subprocess.run([sys.executable, '-c', _FLOOR, str(sets), str(laps), str(TARGET_K)],
                   check=True, cwd=root, env=dict(os.environ, PYTHONPATH=root))
    wall = time.perf_counter() - wall
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - children.ru_utime + after.ru_stime - children.ru_stime


def maxrss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def baseline_set(sim, kp, ki, kd, target_k, steps=None):
    """One set with solve_ivp per control step; returns (metrics dict, seconds, steps run)."""
    from scipy.integrate import solve_ivp

    from thermal_mgmt.model import physics
    from thermal_mgmt.model.metrics import lap_metrics
    from thermal_mgmt.model.pid import anti_windup_code, pid_step, start_bias

    cfg = sim.config
    eng, pump, pid = cfg.engine, cfg.pump, cfg.control.pid
    cap = eng.capacity_j_m2_k
    mode = anti_windup_code(pid.anti_windup)
    n_total = sim.speed_rpm.size if steps is None else steps
    record_from = sim._record_from if steps is None else 0
    temperature, flow = sim._state0[0], sim._state0[1]
    integral = start_bias(False, flow)  # the kernel's start
    previous, filtered, has_previous = temperature, 0.0, True
    temps, flows, heats = [], [], []

    def rhs(_t, y, alpha_c, act, command):
        t_k, m = y
        alpha_eff, _ = physics.effective_water_htc(
            m, eng.reference_htc_w_m2_k, eng.reference_flow_kg_s, eng.reynolds_exponent,
            eng.water_wetted_area_m2, eng.water_heat_capacity_j_kg_k)
        d_t = (eng.area_ratio_chi * alpha_c * (act - t_k)
               + alpha_eff * (eng.inlet_water_temperature_k - t_k)) / cap
        return [d_t, (command - m) / pump.time_constant_s]

    started = time.perf_counter()
    for k in range(n_total):
        alpha_c, act = sim.alpha_c[k], sim.act[k]
        command, integral, filtered, _, _, _ = pid_step(
            integral, previous, filtered, has_previous, target_k, temperature, 0.0, DT_S,
            kp, ki, kd, pid.derivative_filter_s, mode, pid.tracking_time_s,
            pump.min_flow_kg_s, pump.max_flow_kg_s)
        previous = temperature
        if k >= record_from:
            alpha_eff, _ = physics.effective_water_htc(
                flow, eng.reference_htc_w_m2_k, eng.reference_flow_kg_s, eng.reynolds_exponent,
                eng.water_wetted_area_m2, eng.water_heat_capacity_j_kg_k)
            temps.append(temperature)
            flows.append(flow)
            heats.append(eng.water_wetted_area_m2 * alpha_eff
                         * (temperature - eng.inlet_water_temperature_k))
        sol = solve_ivp(rhs, (0.0, DT_S), [temperature, flow], args=(alpha_c, act, command))
        temperature, flow = sol.y[0, -1], sol.y[1, -1]
    elapsed = time.perf_counter() - started
    metrics = lap_metrics(temps, flows, heats, sim.lap.duration_s, cfg.hydraulics)
    return metrics, elapsed, n_total


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--sets', type=int, default=10_000)
    parser.add_argument('--baseline-sets', type=int, default=3)
    parser.add_argument('--repeats', type=int, default=30)
    parser.add_argument('--kernel-repeats', type=int, default=2,
                        help='timed runs of each Monte Carlo kernel (best counts)')
    parser.add_argument('--command-repeats', type=int, default=2,
                        help='timed runs of each whole montecarlo command (best counts)')
    parser.add_argument('--before', metavar='REV',
                        help='also time the whole command of git revision REV (exported to a '
                             'temporary directory), alternating with this tree')
    parser.add_argument('--cold-jit', action='store_true',
                        help='also time compile and cache load in fresh processes')
    _common.add_options(parser)
    args = parser.parse_args()
    if args.smoke:     # every path once, in seconds
        args.sets, args.baseline_sets, args.repeats = 64, 1, 2
        args.kernel_repeats = args.command_repeats = 1

    import numba

    from thermal_mgmt import paths
    from thermal_mgmt.model.lap import load_lap
    from thermal_mgmt.model.params import load_config
    from thermal_mgmt.model.simulate import Simulator, gains_vector
    from thermal_mgmt.studies import montecarlo

    rows = []

    def report(name, value, unit, target=''):
        rows.append((name, value, unit, target))
        print(f'  {name}: {value:.4g} {unit} {target}', file=sys.stderr, flush=True)

    config = load_config(paths.default_config_path())
    lap = load_lap(paths.default_lap_path())
    sim = Simulator(config, lap, dt_s=DT_S, laps=1)
    steps = sim.steps_per_lap
    print(f'lap {lap.duration_s:g} s = {steps} steps at dt {DT_S * 1e3:g} ms; numba threads '
          f'{numba.get_num_threads()}, cpus {os.cpu_count()}', file=sys.stderr)

    # 1. first call: JIT or cache load
    t = time.perf_counter()
    sim.run('pid', TARGET_K)
    report('first Simulator.run (numba cache load or compile)', time.perf_counter() - t, 's')
    t = time.perf_counter()
    sim.run_sets('pid', gains_vector(config.control.pid)[None, :], TARGET_K)
    report('first run_sets (numba cache load or compile)', time.perf_counter() - t, 's')
    if args.cold_jit:
        compile_s, load_s = cold_jit()
        report('fresh process, empty cache: compile run + run_sets', compile_s, 's')
        report('fresh process, cache present: load run + run_sets', load_s, 's')

    # 2. one lap, one set
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        sim.run('pid', TARGET_K)
        times.append(time.perf_counter() - t)
    report('one lap, one set: Simulator.run (median)', statistics.median(times) * 1e3, 'ms',
           '(target < 20 ms)')
    _, _, targets, ff, _ = sim._inputs('pid', TARGET_K, None, 0.0)
    gains = gains_vector(config.control.pid)
    state0 = sim._state0
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        kernel.run_series(kernel.PID, state0, sim.speed_rpm, sim.alpha_c, sim.act, targets, ff,
                          DT_S, 0.0, gains, sim._eng, sim._pmp, 0)
        times.append(time.perf_counter() - t)
    kernel_s = statistics.median(times)
    report('one lap, one set: kernel.run_series only (median)', kernel_s * 1e3, 'ms')
    report('  per step', kernel_s / steps * 1e9, 'ns')

    # 3. Monte Carlo
    box = montecarlo.sample_gains(args.sets, 0, montecarlo.DEFAULT_RANGES, 'sobol')
    montecarlo.run_gain_sets(sim, 'pid', box[:4], TARGET_K)  # warm
    rss_before = maxrss_mib()
    tracemalloc.start()
    t = time.perf_counter()
    montecarlo.run_gain_sets(sim, 'pid', box, TARGET_K)
    mc_s = time.perf_counter() - t
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss_after = maxrss_mib()
    report(f'Monte Carlo {args.sets} sets x 1 lap (run_gain_sets, chunks 2048)', mc_s, 's',
           '(target <= 2.0 s)')
    report('  throughput', args.sets / mc_s, 'sets/s')
    report('  per set-step per core', mc_s * min(numba.get_num_threads(), os.cpu_count())
           / (args.sets * steps) * 1e9, 'ns')
    sets = montecarlo.gain_sets(box, config.control.pid)
    inputs = (kernel.PID, state0, sim.speed_rpm, sim.alpha_c, sim.act, targets, ff, DT_S, 0.0)
    kp, ki, kd = (np.ascontiguousarray(box[:, j]) for j in range(3))
    plain = (kp, ki, kd, sim.alpha_c, sim.act, targets, DT_S, sim._eng, sim._pmp, state0,
             math.exp(-DT_S / config.pump.time_constant_s))
    runs = {'current': lambda: kernel.run_sets(*inputs, sets, sim._eng, sim._pmp, sim._hyd, 0,
                                               steps),
            'plain loop': lambda: reference_loop(*plain)}
    reference_loop(*(a[:8] if a is kp or a is ki or a is kd else a for a in plain))
    timed = {}
    for _ in range(args.kernel_repeats):
        for name, run in runs.items():
            wall, cpu = time.perf_counter(), time.process_time()
            metrics = run()
            timed.setdefault(name, []).append((time.perf_counter() - wall,
                                               time.process_time() - cpu, metrics))
    best = {name: (min(r[0] for r in runs), min(r[1] for r in runs))
            for name, runs in timed.items()}
    for name, (wall, cpu) in best.items():
        report(f'kernel {name}, {args.sets} sets x 1 lap: best wall', wall, 's')
        report(f'kernel {name}: best process CPU', cpu, 's')
    plain_wall, plain_cpu = best['plain loop']
    report('kernel / plain loop, wall', best['current'][0] / plain_wall, 'x',
           f'(target <= {2.0 / 1.45:.2f}x: 2.0 s / 1.45 s)')
    report('kernel / plain loop, process CPU (steadier on a shared machine)',
           best['current'][1] / plain_cpu, 'x')
    report('  target for this machine now: 2.0 s x plain loop / 1.45 s', plain_wall * 2.0 / 1.45,
           's')
    current = timed['current'][0][2]
    report('  max |difference| of the lap mean, current vs plain loop',
           np.max(np.abs(current[:, kernel.M_MEAN_T] - timed['plain loop'][0][2])), 'K',
           '(the plain loop: no derivative filter, same laws otherwise)')

    trees = [('now', ROOT)]
    with tempfile.TemporaryDirectory() as before_root:
        if args.before:
            subprocess.run(f'git -C {ROOT} archive {args.before} | tar -x -C {before_root}',
                           shell=True, check=True)
            trees.insert(0, (f'before ({args.before})', before_root))
        for label, root in trees:
            whole_command(root, args.sets, 1)       # numba's cache of that tree
        commands, floors = {}, []
        for _ in range(args.command_repeats):
            for label, root in trees:
                commands.setdefault(label, []).append(whole_command(root, args.sets, 1))
            floors.append(floor_command(ROOT, args.sets, 1))
    for label, results in commands.items():
        wall, cpu, elapsed = (min(r[j] for r in results) for j in range(3))
        report(f'whole command {label}: montecarlo --samples {args.sets} --laps 1 (best wall)',
               wall, 's', '(target <= 3.5 s)' if label == 'now' else '')
        report(f'  {label}: its process CPU (user + system, all processes)', cpu, 's')
        report(f'  {label}: its compute (elapsed_s)', elapsed, 's',
               '(target <= 2.0 s)' if label == 'now' else '')
    floor_wall = min(f[0] for f in floors)
    report('  floor: fresh process, numpy + numba + cached kernel + compute (best wall)',
           floor_wall, 's')
    report('  floor: its process CPU', min(f[1] for f in floors), 's')
    report('  whole command now / floor, wall', min(r[0] for r in commands['now']) / floor_wall,
           'x', '(what the parser, files and figures add)')
    report('  compute now / plain loop', min(r[2] for r in commands['now']) / plain_wall, 'x',
           f'(target <= {2.0 / 1.45:.2f}x)')
    report('  whole command now / plain loop', min(r[0] for r in commands['now']) / plain_wall,
           'x', f'(target <= {3.5 / 1.45:.2f}x: 3.5 s / 1.45 s)')

    # 6. CLI start-up
    for argv in (['--help'], ['simulate', '--help']):
        walls = []
        for _ in range(3):
            wall = time.perf_counter()
            subprocess.run([sys.executable, '-m', 'thermal_mgmt.cli', *argv], check=True,
                           capture_output=True, env=dict(os.environ, PYTHONPATH=ROOT))
            walls.append(time.perf_counter() - wall)
        report(f'start-up: thermal-mgmt {" ".join(argv)} (fresh process, median of 3)',
               statistics.median(walls), 's')
    loaded = subprocess.run([sys.executable, '-c', _PARSER_MODULES], check=True, text=True,
                            capture_output=True, env=dict(os.environ, PYTHONPATH=ROOT))
    heavy = loaded.stdout.split()
    print(f'  heavy packages the parser imports: {", ".join(heavy) or "none"}', file=sys.stderr)
    rows.append((f'  heavy packages the parser imports: {len(heavy)}', len(heavy), '',
                 '(' + (', '.join(heavy) or 'none of ' + ', '.join(_HEAVY)) + ')'))

    # 5. memory
    report('peak RSS before the Monte Carlo', rss_before, 'MiB')
    report(f'peak RSS after {args.sets} sets', rss_after, 'MiB', '(target < 2048 MiB)')
    report('  tracemalloc peak during it', traced_peak / 2 ** 20, 'MiB')

    # 4. baseline
    chosen = box[np.linspace(0, len(box) - 1, args.baseline_sets).astype(int)]
    base_times, base_steps, diffs = [], 0, []
    for kp, ki, kd in chosen:
        metrics, seconds, n = baseline_set(sim, kp, ki, kd, TARGET_K,
                                           steps=200 if args.smoke else None)
        base_times.append(seconds)
        base_steps += n
        if args.smoke:       # a part of a lap: nothing to compare
            continue
        single = montecarlo.run_gain_sets(sim, 'pid', np.array([[kp, ki, kd]]), TARGET_K)[0]
        diffs.append(abs(metrics['std_temperature_k'] - single[1]))
        diffs.append(abs(metrics['mean_temperature_k'] - single[0]))
    per_set = sum(base_times) / len(base_times) * (sim.speed_rpm.size / base_steps * len(chosen)
                                                   if args.smoke else 1)
    report(f'baseline solve_ivp per control step, per set ({len(chosen)} sets timed)', per_set,
           's')
    report(f'  scaled to {args.sets} sets', per_set * args.sets, 's')
    report('  max |difference| of lap mean/std vs kernel', max(diffs, default=0.0), 'K')
    ratio = per_set * args.sets / mc_s
    report('throughput ratio kernel MC / solve_ivp', ratio, 'x', '(target >= 200x)')

    table = [f'{"measure":<68} {"value":>12}  unit   target', '-' * 100]
    table += [f'{name:<68} {value:>12.4g}  {unit:<6} {target}'
              for name, value, unit, target in rows]
    figures = {' '.join(f'{name.strip()} [{unit}]'.split()) if unit else name.strip():
               float(value) for name, value, unit, _ in rows}
    _common.report(args, 'bench_model', figures, text='\n'.join(table))


if __name__ == '__main__':
    main()
