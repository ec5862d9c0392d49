#!/usr/bin/python3
"""Plots of a csslam_bench --plot_dir folder (Debian's python3-matplotlib).

  /usr/bin/python3 scripts/plot.py DIR
  /usr/bin/python3 scripts/plot.py --perf PERF_BENCHMARK.json DIR  (scripts/perf_scaling.sh)

Writes into DIR: error_over_time.png (per configuration), sweep_separator_size.png and
sweep_comm_lag_s.png (when the sweeps ran), and map_CONFIG_step_K.png (the server's
trajectory in blue, the device's window in red, as in the paper's Fig. 1).
"""
import csv
import glob
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def plot_error_over_time(folder):
    files = sorted(glob.glob(os.path.join(folder, "*_steps.csv")))
    if not files:
        return
    fig, (ax_t, ax_r) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for path in files:
        config = os.path.basename(path)[: -len("_steps.csv")]
        rows = read_csv(path)
        time = [float(r["time_s"]) for r in rows]
        ax_t.plot(time, [float(r["translation_error_m"]) for r in rows], label=config, lw=0.8)
        ax_r.plot(time, [float(r["rotation_error_rad"]) for r in rows], label=config, lw=0.8)
    ax_t.set_ylabel("translation error (m)")
    ax_r.set_ylabel("rotation error (rad)")
    ax_r.set_xlabel("time (s)")
    ax_t.set_yscale("log")
    ax_r.set_yscale("log")
    ax_t.legend(fontsize=8, ncol=2)
    ax_t.set_title("Newest pose against pseudo ground truth")
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "error_over_time.png"), dpi=120)
    plt.close(fig)


def plot_sweep(folder, name, xlabel):
    path = os.path.join(folder, "sweep_%s.csv" % name)
    if not os.path.exists(path):
        return
    rows = read_csv(path)
    configs = []
    for r in rows:
        if r["config"] not in configs:
            configs.append(r["config"])
    fig, (ax_t, ax_r) = plt.subplots(1, 2, figsize=(11, 4))
    for config in configs:
        sel = [r for r in rows if r["config"] == config]
        x = [float(r[name]) for r in sel]
        ax_t.plot(x, [float(r["translation_error_m"]) for r in sel], "o-", label=config)
        ax_r.plot(x, [float(r["rotation_error_rad"]) for r in sel], "o-", label=config)
    for ax, label in ((ax_t, "mean translation error (m)"), (ax_r, "mean rotation error (rad)")):
        ax.set_xlabel(xlabel)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax_t.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "sweep_%s.png" % name), dpi=120)
    plt.close(fig)


def plot_maps(folder):
    for device_path in sorted(glob.glob(os.path.join(folder, "*_snapshot_*_device.csv"))):
        base = device_path[: -len("_device.csv")]
        server_path = base + "_server.csv"
        if not os.path.exists(server_path):
            continue
        config, step = os.path.basename(base).rsplit("_snapshot_", 1)
        server = sorted(read_csv(server_path), key=lambda r: int(r["key"]))
        device = read_csv(device_path)
        fig, ax = plt.subplots(figsize=(7, 7))
        if server:
            ax.plot([float(r["x"]) for r in server], [float(r["y"]) for r in server],
                    "-", color="tab:blue", lw=0.6, label="server (full history)")
        ax.plot([float(r["x"]) for r in device], [float(r["y"]) for r in device], ".",
                color="tab:red", ms=3, label="device window")
        ax.set_aspect("equal")
        ax.set_title("%s at step %s" % (config, step))
        ax.legend(loc="upper right")
        fig.tight_layout()
        fig.savefig(os.path.join(folder, "map_%s_step_%s.png" % (config, step)), dpi=120)
        plt.close(fig)


def plot_perf(json_path, folder):
    """Scaling table and plot from a csslam_perf_benchmark --benchmark_format=json run."""
    import json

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
        elif name.startswith("BM_PseudoGroundTruthStep"):
            row["pgt_step_ms"] = run["step_solve_ms"]
            row["pgt_bound_s"] = run["pgt_bound_s"]
    sizes = sorted(rows)
    lines = ["| poses | server cycle mean (ms) | max (ms) | LM iterations / cycle |"
             " PGT step solve (ms) | PGT whole stream bound (s) |",
             "|---:|---:|---:|---:|---:|---:|"]
    for n in sizes:
        r = rows[n]
        lines.append("| %d | %s | %s | %s | %s | %s |" % (
            n, *["%.1f" % r[k] if k in r else "-" for k in
                 ("cycle_mean_ms", "cycle_max_ms", "lm_iterations", "pgt_step_ms",
                  "pgt_bound_s")]))
    table = "\n".join(lines) + "\n"
    with open(os.path.join(folder, "perf_scaling.md"), "w") as f:
        f.write(table)
    print(table)
    fig, ax = plt.subplots(figsize=(7, 5))
    for key, label in (("cycle_mean_ms", "server cycle, mean"),
                       ("cycle_max_ms", "server cycle, max"),
                       ("pgt_step_ms", "pseudo ground truth, one step")):
        xs = [n for n in sizes if key in rows[n]]
        ax.loglog(xs, [rows[n][key] for n in xs], "o-", label=label)
    ax.axhline(80, color="gray", linestyle="--", label="iSAM2 in the paper (80 ms)")
    ax.set_xlabel("poses in the map")
    ax.set_ylabel("wall time (ms)")
    ax.set_title("Cost against map size (synthetic Manhattan worlds)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "perf_scaling.png"), dpi=120)


def main():
    if len(sys.argv) == 4 and sys.argv[1] == "--perf":
        plot_perf(sys.argv[2], sys.argv[3])
        return
    if len(sys.argv) != 2 or not os.path.isdir(sys.argv[1]):
        sys.exit("usage: plot.py DIR (a csslam_bench --plot_dir folder)")
    folder = sys.argv[1]
    plot_error_over_time(folder)
    plot_sweep(folder, "separator_size", "separator size W")
    plot_sweep(folder, "comm_lag_s", "link lag each way (s)")
    plot_maps(folder)
    print("plots written to %s" % folder)


if __name__ == "__main__":
    main()
