"""The ``speed`` block: the speed targets against what ``make bench`` measured, one table per
host kind (the record of ``tools/speed_record.py``)."""

from __future__ import annotations

from typing import Any

from auvdp_cli.docgen.markdown import markdown_table

#: the host kinds these machines come in, and what the docs call them
HOST_KINDS = {"intel": "Intel Xeon host", "amd": "AMD EPYC host"}
HORIZONS = (5, 20, 40)


def speed(data: Any, args: list[str]) -> str:
    """``speed``: for each host kind, the machine, then a table of target, measured value,
    bound and whether it is met; a host kind with no record says so."""
    hosts = data.get("hosts", {})
    parts = []
    for kind in [*HOST_KINDS, *(k for k in hosts if k not in HOST_KINDS)]:
        title = f"### {HOST_KINDS.get(kind, kind)}"
        entry = hosts.get(kind)
        if entry is None:
            parts.append(f"{title}\n\nNot measured yet: `make bench` on such a host writes it.")
            continue
        header = ["target", "measured", "bound", "met"]
        parts.append(f"{title}\n\n{_host(entry)}\n\n" + markdown_table(header, _rows(entry)))
    return "\n\n".join(parts)


def _host(entry: dict[str, Any]) -> str:
    h = entry["host"]
    start, end = h.get("load_average_start") or [None], h.get("load_average_end") or [None]
    load = f"load average {start[0]:.2f} at the start, {end[0]:.2f} at the end"
    return (
        f"Measured on {entry['date']} on {h['cpu_model']}, {h['cpu_count']} CPUs, casadi "
        f"{h['casadi']}, revision {h['revision']}; {load}."
    )


def _met(ok: bool) -> str:
    return "yes" if ok else "**no**"


def _rows(entry: dict[str, Any]) -> list[list[str]]:
    rows = []
    jobs = entry.get("acados", {}).get("jobs")
    if jobs:
        rounds = entry["acados"]["rounds"]
        for name in ("inmpc", "nmpc"):
            for N in HORIZONS:
                j = jobs.get(f"{name}:{N}")
                if j is None:
                    continue
                fallbacks = j["rti_fallbacks"]
                rows.append(
                    [
                        f"`rti` / acados, {name} N = {N} (median of {rounds} rounds)",
                        f"{j['ratio']:.2f} ({j['rti_ms']:.3f} / {j['acados_ms']:.3f} ms; "
                        f"{fallbacks} / {j['acados_fallbacks']} fallbacks)",
                        "≤ 1, 0 fallbacks",
                        _met(j["ratio"] <= 1 and fallbacks == 0),
                    ]
                )
    elif "acados" in entry:
        rows.append(["`rti` / acados", entry["acados"].get("missing", "-"), "≤ 1", "-"])
    loops = entry.get("loops")
    if loops:
        r, against = loops["ratios"], loops["against"]
        this, other = loops["this"], loops["other"]
        rows += [
            [
                "closed-loop overhead / `rti` inmpc step (N = 5)",
                f"{r['inmpc_overhead_share_of_step']:.2f} "
                f"({this['inmpc']['overhead_ms_per_step']:.3f} / "
                f"{this['inmpc']['step_ms_per_step']:.3f} ms a step)",
                "≤ 0.25",
                _met(r["inmpc_overhead_share_of_step"] <= 0.25),
            ],
            [
                f"PD paper closed loop, {against} / this",
                f"{r['pd_loop_speedup']:.1f}× ({other['pd']['loop_ms_per_step']:.4f} / "
                f"{this['pd']['loop_ms_per_step']:.4f} ms a step)",
                "≥ 20×",
                _met(r["pd_loop_speedup"] >= 20),
            ],
        ]
        if "outside_loops_ratio" in r:
            rows.append(
                [
                    f"`auvdp run paper --no-plots` outside its loops, this / {against}",
                    f"{r['outside_loops_ratio']:.2f} ({this['run']['outside_loops_s']:.2f} / "
                    f"{other['run']['outside_loops_s']:.2f} s)",
                    "≤ 0.5",
                    _met(r["outside_loops_ratio"] <= 0.5),
                ]
            )
    s = entry.get("startup")
    if s:
        rows.append(
            [
                f"a sweep with nothing to do / `auvdp --version` ({s['rounds']} pairs)",
                f"{s['ratio']:.2f} ({s['sweep_noop_s']:.3f} / {s['version_s']:.3f} s)",
                "≤ 2",
                _met(s["ratio"] <= 2),
            ]
        )
    return rows
