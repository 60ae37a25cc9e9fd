"""``neuroctl bench``: every benchmark, side by side with its floor, in one run.

Sections (each a module here, each measuring the thing and its floor in the same process and
minute, alternating, so that load on a shared machine inflates both alike):

    step      ControllerCore.update vs a bare session.run of the same model     (bench.step)
    nn_mpc    learned policy vs the MPC teacher per step, plants 1x1 .. 8x8     (bench.nn_mpc)
    sil       lockstep SIL vs a bare ping-pong, Zenoh and CAN                   (bench.sil)
    realtime  the periodic loop at 1 kHz against the plant bridge              (bench.realtime)
    datagen   neuroctl mpc-data vs the bare OSQP loop                           (bench.datagen)
    training  wall time to the goal of the shipped trainings, from their logs   (bench.training)
"""

from __future__ import annotations

import importlib
import os
import platform
import sys
import time
from pathlib import Path

from neuroctl.bench.common import load_average

SECTIONS = ("step", "nn_mpc", "sil", "realtime", "datagen", "training")
GOALS = {"step_vs_ort": "<= 1.3", "nn_vs_mpc.1x1": "<= 0.5", "nn_vs_mpc.8x8": "<= 0.05", "sil_vs_raw": ">= 0.8",
         "realtime_1khz": "0 misses, p99 jitter <= 250 us (idle 2-core machine)", "datagen_vs_osqp": "<= 1.5"}


def run_all(quick: bool, sections=SECTIONS, progress=None) -> dict:
    raw: dict = {}
    loads: dict = {}
    for i, name in enumerate(sections, 1):
        if progress:
            progress(f"[{i}/{len(sections)}] {name} (load average {load_average()})")
        t0, before = time.perf_counter(), load_average()
        raw[name] = importlib.import_module(f"neuroctl.bench.{name}").run(quick)
        loads[name] = {"load_average": before, "load_average_after": load_average(),
                       "wall_s": round(time.perf_counter() - t0, 1)}
    return summarise(raw, loads, quick)


def summarise(raw: dict, loads: dict, quick: bool) -> dict:
    out: dict = {}
    if "step" in raw:
        out["step_vs_ort"] = raw["step"]["tiny"]["ratio"]
    if "nn_mpc" in raw:
        out["nn_vs_mpc"] = raw["nn_mpc"]["lstmsnn_over_mpc"]
    if "sil" in raw:
        out["sil_vs_raw"] = {k: v["ratio"] for k, v in raw["sil"].items()}
    if "realtime" in raw:
        r = raw["realtime"]
        out["realtime_1khz"] = {"misses": r["misses"], "p99_jitter_us": r["p99_jitter_us"],
                                "p50_jitter_us": r["p50_jitter_us"], "max_jitter_us": r["max_jitter_us"]}
        fifo = r.get("sched_fifo", {})
        out["realtime_1khz"]["sched_fifo"] = {k: fifo[k] for k in ("misses", "p99_jitter_us", "p50_jitter_us",
                                                                   "max_jitter_us", "refused") if k in fifo}
    if "datagen" in raw:
        out["datagen_vs_osqp"] = raw["datagen"]["ratio"]
        out["datagen_vs_osqp_extension"] = raw["datagen"]["ratio_vs_ext"]
    if "training" in raw:
        out["training"] = {k: v.get("wall_s_to_goal", v.get("duration_s")) for k, v in raw["training"].items()}
    out["raw"] = raw
    out["load_average"] = loads
    out["quick"] = quick
    out["host"] = {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": sys.platform}
    return out


def table(res: dict) -> str:
    """The figures as a plain-text table: figure, value, goal, load average while measured."""
    loads = res["load_average"]
    rows = []

    def la(section: str) -> str:
        return " ".join(f"{v:.1f}" for v in loads.get(section, {}).get("load_average", [])[:1]) or "-"

    if "step_vs_ort" in res:
        t = res["raw"]["step"]["tiny"]
        value = (f"{res['step_vs_ort']:.2f}  ({t['core']['median_us']:.1f} vs {t['bare']['median_us']:.1f} us; "
                 f"p99 {t['ratio_p99']:.2f})")
        rows.append(("core.update / session.run (tiny model)", value, GOALS["step_vs_ort"], la("step")))
    for size, r in res.get("nn_vs_mpc", {}).items():
        goal = GOALS.get(f"nn_vs_mpc.{size}", "-")
        row = next(x for x in res["raw"]["nn_mpc"]["rows"] if x["size"] == size and
                   (x["plant"] == "paper_machine" or x["plant"].startswith("random_")))
        rows.append((f"LSTMSNN (stateful) / MPC, {size} ({row['plant']})",
                     f"{r:.3f}  ({row['median_us']['lstmsnn_stateful']:.1f} vs {row['median_us']['mpc']:.1f} us)",
                     goal, la("nn_mpc")))
    for kind, r in res.get("sil_vs_raw", {}).items():
        s = res["raw"]["sil"][kind]
        rows.append((f"SIL lockstep / bare round trip, {kind}", f"{r:.2f}  ({s['lockstep']['steps_per_s']:.0f} vs "
                     f"{s['raw']['round_trips_per_s']:.0f} /s)", GOALS["sil_vs_raw"], la("sil")))
    if "realtime_1khz" in res:
        r = res["realtime_1khz"]
        rows.append(("1 kHz loop: misses / jitter p50, p99, max us",
                     f"{r['misses']} / {r['p50_jitter_us']:.0f}, {r['p99_jitter_us']:.0f}, {r['max_jitter_us']:.0f}",
                     GOALS["realtime_1khz"], la("realtime")))
        f = r["sched_fifo"]
        value = (f"refused: {f['refused']}" if "refused" in f else
                 f"{f['misses']} / {f['p50_jitter_us']:.0f}, {f['p99_jitter_us']:.0f}, {f['max_jitter_us']:.0f}")
        rows.append(("1 kHz loop, SCHED_FIFO: misses / jitter p50, p99, max us", value, GOALS["realtime_1khz"],
                     la("realtime")))
    if "datagen_vs_osqp" in res:
        d = res["raw"]["datagen"]
        rows.append((f"mpc-data / bare OSQP loop ({d['samples']} samples)",
                     f"{res['datagen_vs_osqp']:.2f}  ({d['full_s']:.2f} vs {d['bare_s']:.2f} s)",
                     GOALS["datagen_vs_osqp"], la("datagen")))
        rows.append(("mpc-data / bare loop on OSQP's compiled solver",
                     f"{d['ratio_vs_ext']:.2f}  ({d['full_s']:.2f} vs {d['bare_ext_s']:.2f} s)", "-", la("datagen")))
    for name, v in res.get("raw", {}).get("training", {}).items():
        if v.get("steps_to_goal") is not None:
            val = f"{v['wall_s_to_goal']} s, {v['steps_to_goal']} env steps to the goal (run {v['wall_s']} s)"
        else:
            val = f"{v.get('duration_s')} s (whole command)"
        rows.append((f"training {name}", val, "-", "-"))
    w = [max(len(r[i]) for r in rows + [("figure", "value", "goal", "load")]) for i in range(4)]
    lines = ["  ".join(h.ljust(w[i]) for i, h in enumerate(("figure", "value", "goal", "load")))]
    lines += ["  ".join(c.ljust(w[i]) for i, c in enumerate(r)) for r in rows]
    return "\n".join(lines)


def plot(res: dict, folder: Path) -> list[Path]:
    """The scaling plot: per-step time of each controller against plant size (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res.get("raw", {}).get("nn_mpc", {}).get("rows", [])
    if not rows:
        return []
    folder.mkdir(parents=True, exist_ok=True)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    labels = {"mpc": "MPC teacher (OSQP, N=20, M=10)", "lstmsnn": "LSTMSNN windowed (shipped form)",
              "lstmsnn_stateful": "LSTMSNN stateful (lstmsnn_inc)", "nn": "NN-only"}
    gen = [r for r in rows if r["plant"] == "paper_machine" or r["plant"].startswith("random_")]
    sizes = [int(r["size"].split("x")[0]) for r in gen]
    colours = {"mpc": "C0", "lstmsnn": "C3", "lstmsnn_stateful": "C1", "nn": "C2"}  # the same in both panels
    for key, label in labels.items():
        if key in gen[0]["median_us"]:
            ax.loglog(sizes, [r["median_us"][key] for r in gen], "o-", color=colours[key], label=label)
            if key != "mpc":
                bx.semilogx(sizes, [r["ratio"][key] for r in gen], "o-", color=colours[key], label=label)
    ax.set_xticks(sizes, [f"{n}x{n}" for n in sizes])
    bx.set_xticks(sizes, [f"{n}x{n}" for n in sizes])
    ax.minorticks_off()
    bx.minorticks_off()
    ax.set_xlabel("plant size (inputs x outputs; 1x1 paper machine, others random stable)")
    ax.set_ylabel("median time per controller step [us]")
    bx.set_xlabel("plant size")
    bx.set_ylabel("policy step / MPC step")
    bx.axhline(0.5, color="grey", ls=":", lw=1, label="goal on 1x1 (0.5)")
    bx.axhline(0.05, color="grey", ls="--", lw=1, label="goal on 8x8 (0.05)")
    la = res["load_average"].get("nn_mpc", {}).get("load_average", ["?"])[0]
    fig.suptitle(f"Per-step cost against plant size (one thread; load average {la} while measured)", fontsize=10)
    for a in (ax, bx):
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.tight_layout()
    path = folder / "bench_scaling.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]
