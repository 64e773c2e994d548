"""Figures of a sweep's Dataset (:mod:`microhands.sweeps.results`): pass rates and measures
against the varied parameters.

* no varied parameter: each claim's pass rate over the seeds (bars);
* one: each claim's pass rate, and each measure's median with its min–max band, against it;
* two: a heatmap of the rate at which every claim passes (or of the first measure's median).

More than two varied parameters get no figure (the report's tables hold everything).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

MEASURE_VARIABLES_EXCLUDED = frozenset(
    {"seed_value", "status", "error", "wall_time_s", "claim_value", "claim_passed"}
)


def _parameters(dataset: xr.Dataset) -> list[str]:
    return [d for d in dataset.dims if d not in ("seed", "claim")]


def _measures(dataset: xr.Dataset) -> list[str]:
    return [str(v) for v in dataset.data_vars if v not in MEASURE_VARIABLES_EXCLUDED]


def _axis(dataset: xr.Dataset, name: str) -> tuple[np.ndarray, list[str] | None]:
    values = dataset[name].values
    if np.issubdtype(values.dtype, np.number):
        return values.astype(float), None
    return np.arange(len(values), dtype=float), [str(v) for v in values]


def _log_if_spread(ax: plt.Axes, x: np.ndarray, labels: list[str] | None) -> None:
    """A logarithmic axis for positive values spread over a decade or more (gains, powers)."""
    if labels is None and len(x) > 1 and x.min() > 0 and x.max() / x.min() >= 10:
        ax.set_xscale("log")


def _save(figure: plt.Figure, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def sweep_figures(dataset: xr.Dataset, out_dir: Path) -> list[Path]:
    """Write the figures that suit the sweep's shape into ``out_dir``; return their paths."""
    parameters = _parameters(dataset)
    has_claims = "claim_passed" in dataset
    written = []
    if not parameters and has_claims:
        written.append(_pass_rate_bars(dataset, out_dir / "pass_rates.png"))
    elif len(parameters) == 1:
        if has_claims:
            written.append(_pass_rate_lines(dataset, parameters[0], out_dir / "pass_rates.png"))
        if _measures(dataset):
            written.append(_measure_lines(dataset, parameters[0], out_dir / "measures.png"))
    elif len(parameters) == 2:
        written.append(_heatmap(dataset, parameters, out_dir / "heatmap.png"))
    return written


def _pass_rate_bars(dataset: xr.Dataset, path: Path) -> Path:
    rate = dataset["claim_passed"].mean("seed", skipna=True).values
    names = [str(n) for n in dataset["claim"].values]
    figure, ax = plt.subplots(figsize=(7.5, 0.4 * len(names) + 1.5))
    ax.barh(np.arange(len(names)), 100 * rate, color="tab:blue", label="pass rate")
    ax.set_yticks(np.arange(len(names)), names)
    ax.invert_yaxis()
    ax.set_xlim(0, 100)
    ax.set_xlabel(f"pass rate over {dataset.sizes['seed']} seeds (%)")
    ax.set_title(f"{dataset.attrs.get('base', '')}, {dataset.attrs.get('plant', '')} plant")
    return _save(figure, path)


def _pass_rate_lines(dataset: xr.Dataset, parameter: str, path: Path) -> Path:
    x, labels = _axis(dataset, parameter)
    rate = dataset["claim_passed"].mean("seed", skipna=True)
    figure, ax = plt.subplots(figsize=(7.5, 4.5))
    styles = ("-", "--", ":", "-.")
    markers = ("o", "s", "^", "v", "D", "P", "X")
    for j, name in enumerate(dataset["claim"].values):
        ax.plot(x, 100 * rate.isel(claim=j).values, linestyle=styles[j % len(styles)],
                marker=markers[j % len(markers)], label=str(name))  # fmt: skip
    _log_if_spread(ax, x, labels)
    ax.set_xlabel(parameter)
    if labels:
        ax.set_xticks(x, labels)
    ax.set_ylabel(f"pass rate over {dataset.sizes['seed']} seeds (%)")
    ax.set_ylim(-5, 105)
    ax.legend(fontsize="small")
    return _save(figure, path)


def _measure_lines(dataset: xr.Dataset, parameter: str, path: Path) -> Path:
    x, labels = _axis(dataset, parameter)
    names = _measures(dataset)
    figure, axes = plt.subplots(len(names), 1, figsize=(7.5, 2.6 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        data = dataset[name]
        ax.fill_between(x, data.min("seed").values, data.max("seed").values, alpha=0.25,
                        label="min–max over seeds")  # fmt: skip
        ax.plot(x, data.median("seed").values, marker="o", label="median")
        unit = data.attrs.get("units", "1")
        ax.set_ylabel(name if unit == "1" else f"{name} ({unit})")
        ax.legend(fontsize="small")
        if labels:
            ax.set_xticks(x, labels)
        _log_if_spread(ax, x, labels)
    axes[-1, 0].set_xlabel(parameter)
    return _save(figure, path)


def _heatmap(dataset: xr.Dataset, parameters: list[str], path: Path) -> Path:
    first, second = parameters
    if "claim_passed" in dataset:
        every = (dataset["claim_passed"] == 1).all("claim") & dataset["claim_passed"].notnull().all(
            "claim"
        )
        grid = 100 * every.mean("seed").transpose(second, first).values
        title = "runs in which every claim passes (%)"
    else:
        name = _measures(dataset)[0]
        grid = dataset[name].median("seed").transpose(second, first).values
        title = f"median {name}"
    x, xlabels = _axis(dataset, first)
    y, ylabels = _axis(dataset, second)
    figure, ax = plt.subplots(figsize=(7.0, 5.0))
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(np.arange(len(x)), xlabels or [f"{v:g}" for v in x])
    ax.set_yticks(np.arange(len(y)), ylabels or [f"{v:g}" for v in y])
    ax.set_xlabel(first)
    ax.set_ylabel(second)
    figure.colorbar(image, ax=ax, label=title)
    middle = np.nanmean([np.nanmin(grid), np.nanmax(grid)]) if np.isfinite(grid).any() else 0.0
    for (i, j), value in np.ndenumerate(grid):
        if np.isfinite(value):
            colour = "k" if value > middle else "w"  # readable on viridis' light and dark ends
            ax.text(j, i, f"{value:.3g}", ha="center", va="center", color=colour, fontsize=8)
    return _save(figure, path)
