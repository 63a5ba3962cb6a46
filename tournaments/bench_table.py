"""The table ``racearena bench`` prints of its result."""

from __future__ import annotations

from typing import Any

from tournaments.bench import PAPER_PROTOCOL_SECONDS

# --- the table --------------------------------------------------------------------------------


def _rate(v: float) -> str:
    if v >= 1e6:
        return f"{v / 1e6:.2f} M"
    if v >= 1e3:
        return f"{v / 1e3:.1f} k"
    return f"{v:.1f}"


def format_table(result: dict[str, Any]) -> str:
    """The human-readable table of a :func:`run_bench` result: every figure per wall-clock
    second and per CPU second, its ratio to the hand-written baseline and its target."""
    ratio = result["ratio_to_naive"]
    targets = result["targets"]
    m = result["machine"]
    lines = [
        f"machine: {m['cpu']}, {m['usable_cores']} cores, load {m['load_average_1min']:.1f} "
        f"-> {m['load_average_1min_end']:.1f}; python {m['python']}, numpy {m['numpy']}, "
        f"numba {m['numba']} ({m['numba_threads']} threads, {m['numba_threading_layer']})",
        "",
        f"{'figure':<44}{'per s':>10}{'per CPU s':>11}{'x naive':>9}  target",
    ]
    if result["quick"]:
        lines[1:1] = ["quick: tiny sizes, to check that the bench runs; the figures mean little "
                      "and no target is judged"]

    def row(name: str, value: str, cpu: str = "", x: float | None = None,
            key: str | None = None) -> None:
        x_text = f"{x:.1f}" if x is not None else ""
        t_text = ""
        if key is not None:
            t = targets[key]
            verdict = "not judged" if t["met"] is None else "met" if t["met"] else "missed"
            t_text = f"{_rate(t['target'])} {verdict}"
        lines.append(f"{name:<44}{value:>10}{cpu:>11}{x_text:>9}  {t_text}".rstrip())

    def rates(d: dict[str, Any], name: str = "car_steps") -> tuple[str, str]:
        return _rate(d[f"{name}_per_second"]), _rate(d[f"{name}_per_cpu_second"])

    tt = result["time_trial"]
    row(f"time trials, {tt['drivers']} x {tt['starts']} cars (car-steps)", *rates(tt),
        ratio["time_trial_car_steps_per_second"], "time_trial_car_steps_per_second")
    row("  the same, 1 numba thread", *rates(result["time_trial_1_thread"]),
        ratio["time_trial_car_steps_per_second_1_thread"])
    pool = result["process_backend"]
    if pool.get("available"):
        serial = _rate(pool["serial_car_steps_per_second"])
        row(f"  process pool, {pool['jobs']} workers (serial {serial})",
            _rate(pool["process_car_steps_per_second"]), "",
            ratio["process_car_steps_per_second"])
    else:
        lines.append(f"  process pool: {pool['note']}")
    race = result["race"]
    row(f"races, {race['races']} x {race['race_size']} cars (car-steps)", *rates(race),
        ratio["race_car_steps_per_second"], "race_car_steps_per_second")
    row("  the same, 1 numba thread", *rates(result["race_1_thread"]),
        ratio["race_car_steps_per_second_1_thread"])
    row("  the step loop", *rates(race, "step_loop_car_steps"),
        ratio["race_step_loop_car_steps_per_second"])
    env = result["env"]
    row(f"env, {env['cars']} cars (env steps)", *rates(env, "env_steps"),
        ratio["env_car_steps_per_second"], "env_steps_per_second")
    vector = result["vector_env"]
    row(f"  vector env, {vector['races']} x {vector['cars']} cars (car-steps)", *rates(vector),
        ratio["vector_env_car_steps_per_second"])
    p = result["paper_protocol"]
    row(f"paper protocol {p['population']} x {p['generations']} (seconds)",
        f"{p['seconds']:.1f}", f"{p['cpu_seconds']:.1f}", ratio["paper_protocol_seconds"])
    t = targets["paper_protocol_speedup"]
    row("  speed-up over the paper's 262 s", f"{t['measured']:.1f}x",
        f"{PAPER_PROTOCOL_SECONDS / p['cpu_seconds']:.1f}x", None, "paper_protocol_speedup")
    p1 = result["paper_protocol_1_thread"]
    row("  the same, 1 numba thread (seconds)", f"{p1['seconds']:.1f}",
        f"{p1['cpu_seconds']:.1f}", ratio["paper_protocol_1_thread_seconds"])
    row("hand-written baseline (car-steps)", *rates(result["naive"]), 1.0)
    mem = result["memory"]
    row(f"peak memory a car at {mem['cars']} cars (bytes)",
        f"{result['peak_memory_bytes_per_car']:.0f}")
    row("  the step loop (bytes)", f"{mem['step_loop_peak_bytes_per_car']:.0f}")
    for title, key in (("batch size", "time_trials_by_batch"),
                       ("tracks in one batch", "time_trials_by_tracks")):
        one = result[f"{key}_1_thread"]
        lines += ["", f"time trials by {title}, car-steps per second (wall clock):",
                  f"{'':>8}{'compiled':>11}{'1 thread':>11}{'step loop':>12}"
                  f"{'core alone':>12}{'act alone':>11}"]
        for k, d in result[key].items():
            lines.append(f"{k:>8}{_rate(d['car_steps_per_second']):>11}"
                         f"{_rate(one[k]['car_steps_per_second']):>11}"
                         f"{_rate(d['step_loop_car_steps_per_second']):>12}"
                         f"{_rate(d['core_car_steps_per_second']):>12}"
                         f"{_rate(d['policy_car_steps_per_second']):>11}")
    same = "yes" if result["compiled_matches_step_loop"] else "NO (a bug: see the rows)"
    lim = result["limit"]
    work = lim["work"]
    lines += [
        "",
        f"compiled path equals the step loop, bit for bit: {same}",
        "",
        f"machine limit {_rate(lim['limit_car_steps_per_second'])} car-steps/s (compute "
        f"{_rate(lim['compute_bound_car_steps_per_second'])}, memory "
        f"{_rate(lim['memory_bound_car_steps_per_second'])}; {work['flops_total']:.0f} flops "
        f"and {work['bytes_streamed']:.0f} bytes a car-step);",
        f"numpy at best {_rate(lim['numpy_bound_car_steps_per_second'])}; the time trials "
        f"reach {100 * lim['fraction_of_limit']:.1f} % of the limit, the best batch "
        f"({lim['best_cars']} cars) {100 * lim['best_fraction_of_limit']:.1f} %",
        f"bench took {result['seconds']:.0f} s",
    ]
    for name, text in result.get("profile", {}).items():
        lines += ["", f"cProfile, {name}:", text]
    return "\n".join(lines)


__all__ = ["format_table"]
