#!/usr/bin/python3
"""Plots of a csslam_bench --plot_dir folder (Debian's python3-matplotlib).

  /usr/bin/python3 scripts/plot.py DIR
  /usr/bin/python3 scripts/plot.py --perf PERF_BENCHMARK.json DIR [BEFORE.json]
      (scripts/perf_scaling.sh; BEFORE.json: an older binary's run, side by side)

Writes into DIR: error_over_time.png (one row of panels per configuration, in the
table's order), table.png (the table as bars, ours beside the paper's),
sweep_separator_size.png and sweep_comm_lag_s.png (when the sweeps ran), and
map_CONFIG_step_K.png (the reference trajectory in grey, the server's map in blue, the
device's window in red, as in the paper's Fig. 1). Titles name the dataset and setting
(csslam_bench's plot_info.json).
"""
import csv
import glob
import json
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def read_info(folder):
    """csslam_bench's plot_info.json: dataset, setting and the table in its order."""
    path = os.path.join(folder, "plot_info.json")
    if not os.path.exists(path):
        return {"dataset": "", "setting": "", "rows": []}
    with open(path) as f:
        return json.load(f)


def title(info, what):
    head = "%s: %s" % (info["dataset"], what) if info["dataset"] else what
    return head + ("\n" + info["setting"] if info["setting"] else "")


def table_order(info, configs):
    """The configurations in the table's order (then any others, sorted)."""
    order = [r["config"] for r in info["rows"] if r["config"] in configs]
    return order + sorted(c for c in configs if c not in order)


def smoothed(values, window=15):
    """Running median over `window` steps: the trend of a noisy per-step error."""
    half = window // 2
    out = []
    for i in range(len(values)):
        part = sorted(values[max(0, i - half): i + half + 1])
        out.append(part[len(part) // 2])
    return out


def plot_error_over_time(folder, info):
    """One row of panels per configuration (translation, rotation), in the table's order:
    the per-step error faint, its running median bold, so the rows can be told apart."""
    files = {os.path.basename(p)[: -len("_steps.csv")]: p
             for p in glob.glob(os.path.join(folder, "*_steps.csv"))}
    if not files:
        return
    configs = table_order(info, files)
    fig, axes = plt.subplots(len(configs), 2, figsize=(11, 1.6 * len(configs) + 1.2),
                             sharex=True, sharey="col", squeeze=False)
    for row, config in enumerate(configs):
        rows = read_csv(files[config])
        time = [float(r["time_s"]) for r in rows]
        for col, (key, color) in enumerate((("translation_error_m", "tab:blue"),
                                            ("rotation_error_rad", "tab:orange"))):
            ax = axes[row][col]
            values = [float(r[key]) for r in rows]
            ax.plot(time, values, color=color, lw=0.5, alpha=0.35)
            ax.plot(time, smoothed(values), color=color, lw=1.4)
            ax.set_yscale("symlog", linthresh=1e-3 if col == 0 else 1e-4)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(config, rotation=0, ha="right", va="center", fontsize=9)
    axes[0][0].set_title("translation error (m)")
    axes[0][1].set_title("rotation error (rad)")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title(info, "newest pose against the pseudo ground truth "
                             "(faint: per step; bold: running median of 15 steps)"),
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "error_over_time.png"), dpi=120)
    plt.close(fig)


def plot_table(folder, info):
    """The table as bars: mean translation and rotation error, ours beside the paper's."""
    rows = info["rows"]
    if not rows:
        return
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    x = range(len(rows))
    width = 0.4
    for ax, key, paper_key, label in (
            (axes[0], "translation_error_m", "paper_translation_m", "mean translation error (m)"),
            (axes[1], "rotation_error_rad", "paper_rotation_rad", "mean rotation error (rad)")):
        ax.bar([i - width / 2 for i in x], [r[key] or 0 for r in rows], width,
               label="csslam", color="tab:blue")
        paper = [r.get(paper_key) for r in rows]
        if any(p is not None for p in paper):
            ax.bar([i + width / 2 for i in x], [p or 0 for p in paper], width,
                   label="paper", color="tab:gray")
        ax.set_xticks(list(x))
        ax.set_xticklabels([r["config"] for r in rows], rotation=30, ha="right")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(title(info, "mean error of the newest pose per step"), fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "table.png"), dpi=120)
    plt.close(fig)


def plot_sweep(folder, info, name, xlabel):
    path = os.path.join(folder, "sweep_%s.csv" % name)
    if not os.path.exists(path):
        return
    rows = read_csv(path)
    configs = []
    for r in rows:
        if r["config"] not in configs:
            configs.append(r["config"])
    fig, (ax_t, ax_r) = plt.subplots(1, 2, figsize=(12, 4.2))
    for config in table_order(info, configs):
        sel = [r for r in rows if r["config"] == config]
        x = [float(r[name]) for r in sel]
        ax_t.plot(x, [float(r["translation_error_m"]) for r in sel], "o-", label=config)
        ax_r.plot(x, [float(r["rotation_error_rad"]) for r in sel], "o-", label=config)
    for ax, label in ((ax_t, "mean translation error (m)"), (ax_r, "mean rotation error (rad)")):
        ax.set_xlabel(xlabel)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax_r.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(title(info, "error against " + xlabel), fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "sweep_%s.png" % name), dpi=120)
    plt.close(fig)


def read_tum_xy(path, before_s):
    """x, y of a TUM file's poses stamped before `before_s`."""
    xs, ys = [], []
    if os.path.exists(path):
        for line in open(path):
            if line.startswith("#"):
                continue
            t, x, y = (float(v) for v in line.split()[:3])
            if t < before_s:
                xs.append(x)
                ys.append(y)
    return xs, ys


def plot_maps(folder, info):
    """The map at a snapshot step: the reference (the final batch optimum of the poses
    that had arrived), the server's map and the device's window, in metres."""
    period = None
    match = re.search(r"(\d+) poses/step every ([0-9.e-]+) s", info.get("setting", ""))
    if match:
        period = float(match.group(2))
    for device_path in sorted(glob.glob(os.path.join(folder, "*_snapshot_*_device.csv"))):
        base = device_path[: -len("_device.csv")]
        server_path = base + "_server.csv"
        if not os.path.exists(server_path):
            continue
        config, step = os.path.basename(base).rsplit("_snapshot_", 1)
        server = sorted(read_csv(server_path), key=lambda r: int(r["key"]))
        device = read_csv(device_path)
        fig, ax = plt.subplots(figsize=(8.5, 7))
        if period is not None:
            xs, ys = read_tum_xy(os.path.join(folder, config + "_ground_truth_map.tum"),
                                 (int(step) + 1) * period)
            if xs:
                ax.plot(xs, ys, "-", color="0.55", lw=2.2,
                        label="reference (batch optimum)")
        if server:
            ax.plot([float(r["x"]) for r in server], [float(r["y"]) for r in server],
                    "-", color="tab:blue", lw=0.7, label="server map (full history)")
        ax.plot([float(r["x"]) for r in device], [float(r["y"]) for r in device], ".",
                color="tab:red", ms=3, label="device window")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
        ax.set_title(title(info, "%s at step %s" % (config, step)), fontsize=10)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig.tight_layout()
        fig.savefig(os.path.join(folder, "map_%s_step_%s.png" % (config, step)), dpi=120)
        plt.close(fig)


def read_perf(json_path):
    """Rows by map size from a csslam_perf_benchmark --benchmark_format=json run."""
    with open(json_path) as f:
        runs = json.load(f)["benchmarks"]
    rows = {}
    for run in runs:
        name = run["name"]
        if "poses:" not in name or run.get("run_type") == "aggregate":
            continue
        poses = int(name.split("poses:")[1].split("/")[0])
        row = rows.setdefault(poses, {})
        if name.startswith("BM_ServerScaling"):
            row["cycle_mean_ms"] = run["cycle_mean_ms"]
            row["cycle_max_ms"] = run["cycle_max_ms"]
            row["lm_iterations"] = run["lm_iterations_mean"]
            for key in ("factor_share", "system_MB", "peak_rss_MB"):
                if key in run:
                    row[key] = run[key]
        elif name.startswith("BM_PseudoGroundTruthStep"):
            row["pgt_step_ms"] = run["step_solve_ms"]
            row["pgt_bound_s"] = run["pgt_bound_s"]
    return rows


def plot_perf(json_path, folder, before_path=None):
    """Scaling table and plot from a csslam_perf_benchmark --benchmark_format=json run,
    beside a run of an older binary (before_path) when given."""
    rows = read_perf(json_path)
    before = read_perf(before_path) if before_path else {}
    sizes = sorted(set(rows) | set(before))
    fmt = lambda r, k, f="%.1f": f % r[k] if k in r else "-"
    if before:
        lines = ["| poses | cycle mean before (ms) | after (ms) | max before (ms) | after (ms) |"
                 " LM iterations before / after | factorization share after |"
                 " kept system after (MB) | peak RSS before / after (MB) |",
                 "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for n in sizes:
            a, b = rows.get(n, {}), before.get(n, {})
            lines.append("| %d | %s | %s | %s | %s | %s / %s | %s | %s | %s / %s |" % (
                n, fmt(b, "cycle_mean_ms"), fmt(a, "cycle_mean_ms"), fmt(b, "cycle_max_ms"),
                fmt(a, "cycle_max_ms"), fmt(b, "lm_iterations"), fmt(a, "lm_iterations"),
                fmt(a, "factor_share", "%.2f"), fmt(a, "system_MB"), fmt(b, "peak_rss_MB"),
                fmt(a, "peak_rss_MB")))
    else:
        lines = ["| poses | server cycle mean (ms) | max (ms) | LM iterations / cycle |"
                 " PGT step solve (ms) | PGT whole stream bound (s) |",
                 "|---:|---:|---:|---:|---:|---:|"]
        for n in sizes:
            r = rows[n]
            lines.append("| %d | %s | %s | %s | %s | %s |" % (
                n, *[fmt(r, k) for k in
                     ("cycle_mean_ms", "cycle_max_ms", "lm_iterations", "pgt_step_ms",
                      "pgt_bound_s")]))
    table = "\n".join(lines) + "\n"
    with open(os.path.join(folder, "perf_scaling.md"), "w") as f:
        f.write(table)
    print(table)
    fig, ax = plt.subplots(figsize=(7, 5))
    for data, style, tag in ((rows, "o-", ""), (before, "s--", " (before)")):
        for key, label in (("cycle_mean_ms", "server cycle, mean"),
                           ("cycle_max_ms", "server cycle, max"),
                           ("pgt_step_ms", "pseudo ground truth, one step")):
            xs = [n for n in sorted(data) if key in data[n]]
            if xs:
                ax.loglog(xs, [data[n][key] for n in xs], style, label=label + tag)
    ax.axhline(80, color="gray", linestyle="--", label="iSAM2 in the paper (80 ms)")
    ax.set_xlabel("poses in the map")
    ax.set_ylabel("wall time (ms)")
    ax.set_title("Cost against map size (synthetic Manhattan worlds)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "perf_scaling.png"), dpi=120)


def main():
    if len(sys.argv) in (4, 5) and sys.argv[1] == "--perf":
        plot_perf(sys.argv[2], sys.argv[3], sys.argv[4] if len(sys.argv) == 5 else None)
        return
    if len(sys.argv) != 2 or not os.path.isdir(sys.argv[1]):
        sys.exit("usage: plot.py DIR (a csslam_bench --plot_dir folder)")
    folder = sys.argv[1]
    info = read_info(folder)
    plot_error_over_time(folder, info)
    plot_table(folder, info)
    plot_sweep(folder, info, "separator_size", "separator size W")
    plot_sweep(folder, info, "comm_lag_s", "link lag each way (s)")
    plot_maps(folder, info)
    print("plots written to %s" % folder)


if __name__ == "__main__":
    main()
