"""``pavlov experiment features``: the paper's feature-detector results (section 4.1) as a command.

Collects occupancy grids along wander routes (specular sonar included), labels them with the
oracle, and trains the shared-quadrant detector on 218 grids (872 quadrant patterns); tests on
95 grids (380 patterns) from a separate route. Early stopping and model selection use a third,
separate validation route, never the test route. Writes ``DIR/results.json``,
``DIR/report.md``, ``DIR/detector.pt`` (checkpoint) and PNG plots: learning curve, confusion
matrix (Table 1), ablation (shared-quadrant vs whole-grid) and example grids (Figure 9).

    python -c "from core.experiments import features; features.main(['--out', 'DIR'])"
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from core.experiments import args as arg_types
from core.experiments.datasets import GridDataset, collect_grids
from core.labels import FEATURES
from core.learn import TrainConfig, Trainer, predict_features, quadrants_from_grid
from core.learn.trainer import OPTIMIZERS, TrainResult
from core.world import load_world
from core.world.model import World

PAPER_ACCURACY: float = 322 / 380
ABLATION_SIZES: tuple[int, ...] = (50, 100, 200, 436, 872)
"""Training sizes of the ablation, in quadrant patterns (a grid gives four)."""
LEARNING_RATES: dict[str, float] = {"quickprop": 0.05, "adam": 0.01, "rprop": 0.01}
"""Per-optimizer step sizes, tuned once on the validation route."""
MEAN_ERROR_THRESHOLD: float = 0.05
"""Per-pattern counterpart of the paper's "total error < 1" (see the report)."""


@dataclass(frozen=True)
class Sizes:
    """How much data and training one run uses (the full run or ``--quick``)."""

    n_train: int = 218
    n_val: int = 60
    n_test: int = 95
    epochs: int = 500  # most epochs of a run to the target error
    ablation_epochs: int = 400
    ablation_patience: int = 60
    ablation_sizes: tuple[int, ...] = ABLATION_SIZES
    seeds: int = 5


QUICK = Sizes(n_train=24, n_val=8, n_test=12, epochs=30, ablation_epochs=20,
              ablation_patience=10, ablation_sizes=(16, 48), seeds=2)  # fmt: skip

GRID_COLLECTION = {"warmup": 20, "every": 10, "grids_per_episode": 3}
"""Wander settings: 3 grids per episode, 20 steps to fill the grid, then 10 apart. Longer
episodes give grids carried further by odometry (blurred, drifted) and test worse."""


def progress(message: str) -> None:
    """One progress line on stderr."""
    print(f"[features] {message}", file=sys.stderr, flush=True)


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="pavlov experiment features", description=__doc__)
    parser.add_argument("--map", default=None, help="map JSON file (default: built-in office)")
    parser.add_argument(
        "--seed", type=arg_types.seed, default=0, help="seeds routes, splits and nets"
    )
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--quick", action="store_true", help="tiny run (tests)")
    return parser.parse_args(argv)


def collect_splits(world: World, seed: int, sizes: Sizes) -> dict[str, GridDataset]:
    """Train, validation and test grids from three separate routes (independent seeds)."""
    route_seeds = np.random.SeedSequence(seed).generate_state(3)
    counts = {"train": sizes.n_train, "val": sizes.n_val, "test": sizes.n_test}
    return {
        split: collect_grids(world, seed=int(s), n_grids=n, **GRID_COLLECTION)
        for (split, n), s in zip(counts.items(), route_seeds, strict=True)
    }


def model_inputs(model: str, grids: np.ndarray) -> torch.Tensor:
    """(N, 4, 16, 32) quadrants for the shared detector, (N, 32, 32) grids for whole-grid."""
    tensor = torch.from_numpy(grids)
    return quadrants_from_grid(tensor) if model == "shared_quadrant" else tensor


def train(
    config: TrainConfig, train_set: GridDataset, val_set: GridDataset
) -> tuple[Trainer, TrainResult, float]:
    """Train one detector; returns the trainer (best-validation weights), result, seconds."""
    trainer = Trainer(
        config,
        model_inputs(config.model, train_set.grids),
        torch.from_numpy(train_set.labels),
        val_inputs=model_inputs(config.model, val_set.grids),
        val_targets=torch.from_numpy(val_set.labels),
    )
    start = time.perf_counter()
    result = trainer.run()
    return trainer, result, time.perf_counter() - start


def test_accuracy(trainer: Trainer, test_set: GridDataset) -> tuple[float, np.ndarray]:
    """Pattern accuracy on the test set and the (B, 4) predicted labels."""
    predicted, _ = predict_features(
        trainer.model, model_inputs(trainer.config.model, test_set.grids)
    )
    return float((predicted == test_set.labels).mean()), predicted


def confusion(predicted: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, list]:
    """Counts [percept, true] and the column-normalised matrix (None for empty columns)."""
    n = len(FEATURES)
    counts = np.zeros((n, n), dtype=np.int64)
    np.add.at(counts, (predicted.ravel(), true.ravel()), 1)
    totals = counts.sum(axis=0)
    normalised = [
        [float(counts[r, c] / totals[c]) if totals[c] else None for c in range(n)] for r in range(n)
    ]
    return counts, normalised


def first_epoch_below(values: list[float], threshold: float) -> int | None:
    """1-based epoch of the first value below ``threshold``, or None."""
    return next((i + 1 for i, v in enumerate(values) if v < threshold), None)


def paper_config(optimizer: str, seed: int, sizes: Sizes) -> TrainConfig:
    """The paper's protocol: batch training until total error < 1 (or ``sizes.epochs``);
    the weights of the best validation epoch are kept."""
    return TrainConfig(
        model="shared_quadrant",
        optimizer=optimizer,
        lr=LEARNING_RATES[optimizer],
        hidden=32,
        epochs=sizes.epochs,
        patience=0,
        target_total_error=1.0,
        seed=seed,
    )


def compare_optimizers(
    splits: dict[str, GridDataset], seed: int, sizes: Sizes
) -> dict[str, dict[str, float | None]]:
    """Each optimizer under the paper's protocol over ``sizes.seeds`` seeds."""
    table: dict[str, dict[str, float | None]] = {}
    for optimizer in OPTIMIZERS:
        accuracies, epochs, seconds = [], [], []
        for k in range(sizes.seeds):
            trainer, result, elapsed = train(
                paper_config(optimizer, seed + k, sizes), splits["train"], splits["val"]
            )
            accuracies.append(test_accuracy(trainer, splits["test"])[0])
            errors = [m.train_total_error for m in result.history]
            epochs.append(first_epoch_below(errors, 1.0) or np.nan)
            seconds.append(elapsed)
        reached = [e for e in epochs if np.isfinite(e)]
        table[optimizer] = {
            "test_accuracy_mean": float(np.mean(accuracies)),
            "test_accuracy_std": float(np.std(accuracies)),
            "epoch_below_1_mean": float(np.mean(reached)) if reached else None,
            "runs_below_1": len(reached),
            "train_s_mean": float(np.mean(seconds)),
        }
        progress(
            f"optimizer {optimizer}: test accuracy {np.mean(accuracies):.3f} "
            f"+- {np.std(accuracies):.3f}, {np.mean(seconds):.2f} s per run"
        )
    return table


def recommend(optimizers: dict[str, dict[str, float | None]]) -> str:
    """The live app's optimizer: the fastest of those whose mean test accuracy is within
    max(0.005, the best's standard deviation) of the best mean (differences below that are
    seed noise)."""
    top = max(optimizers.values(), key=lambda o: o["test_accuracy_mean"])
    slack = max(0.005, top["test_accuracy_std"])
    close = [n for n, o in optimizers.items()
             if o["test_accuracy_mean"] >= top["test_accuracy_mean"] - slack]  # fmt: skip
    return min(close, key=lambda n: optimizers[n]["train_s_mean"])


def ablation(
    splits: dict[str, GridDataset], optimizer: str, seed: int, sizes: Sizes
) -> dict[str, object]:
    """Shared-quadrant vs whole-grid on the same random subsets of training grids.

    A size of ``s`` patterns means ``ceil(s / 4)`` grids: the shared detector sees their
    ``4 ceil(s / 4)`` quadrant patterns, the whole-grid net the grids themselves.
    """
    train_set, results = splits["train"], {"shared_quadrant": {}, "whole_grid": {}}
    grids_used = [min(len(train_set), int(np.ceil(size / 4))) for size in sizes.ablation_sizes]
    for size, n_grids in zip(sizes.ablation_sizes, grids_used, strict=True):
        for model in results:
            accuracies = []
            for k in range(sizes.seeds):
                rng = np.random.default_rng([seed, size, k])
                chosen = np.sort(rng.choice(len(train_set), size=n_grids, replace=False))
                subset = GridDataset(*(getattr(train_set, f)[chosen] for f in
                                       ("grids", "labels", "poses", "episodes")))  # fmt: skip
                config = TrainConfig(
                    model=model,
                    optimizer=optimizer,
                    lr=LEARNING_RATES[optimizer],
                    epochs=sizes.ablation_epochs,
                    patience=sizes.ablation_patience,
                    seed=seed + k,
                )
                trainer, _, _ = train(config, subset, splits["val"])
                accuracies.append(test_accuracy(trainer, splits["test"])[0])
            results[model][str(size)] = {
                "mean": float(np.mean(accuracies)),
                "std": float(np.std(accuracies)),
                "runs": [float(a) for a in accuracies],
            }
            progress(f"ablation {model} {size} patterns: {np.mean(accuracies):.3f}")
    return {"sizes": list(sizes.ablation_sizes), "grids": grids_used, "optimizer": optimizer,
            **results}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run the experiment; returns 0. See the module docstring."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    torch.set_num_threads(1)
    sizes = QUICK if args.quick else Sizes()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    world = load_world(args.map)
    progress(f"map {world.name!r}: collecting {sizes.n_train}/{sizes.n_val}/{sizes.n_test} grids")
    splits = collect_splits(world, args.seed, sizes)
    balance = {
        split: dict(zip(FEATURES, np.bincount(d.labels.ravel(), minlength=4).tolist(), strict=True))
        for split, d in splits.items()
    }
    progress(f"class counts {balance}")

    config = paper_config("quickprop", args.seed, sizes)
    progress_every = max(1, sizes.epochs // 10)
    trainer = Trainer(
        config,
        model_inputs(config.model, splits["train"].grids),
        torch.from_numpy(splits["train"].labels),
        val_inputs=model_inputs(config.model, splits["val"].grids),
        val_targets=torch.from_numpy(splits["val"].labels),
        on_epoch_end=[lambda m: m.epoch % progress_every == 0 and progress(
            f"epoch {m.epoch}: total error {m.train_total_error:.2f}, val acc {m.val_accuracy:.3f}"
        )],
    )  # fmt: skip
    start = time.perf_counter()
    result = trainer.run()
    train_s = time.perf_counter() - start
    trainer.save_checkpoint(out / "detector.pt")
    accuracy, predicted = test_accuracy(trainer, splits["test"])
    progress(f"quickprop: test accuracy {accuracy:.3f} ({result.status}, epoch {result.epoch})")
    counts, normalised = confusion(predicted, splits["test"].labels)
    n_patterns = splits["train"].labels.size
    curve = [m.train_total_error for m in result.history]
    per_pattern = [e / n_patterns for e in curve]

    optimizers = compare_optimizers(splits, args.seed, sizes)
    best = recommend(optimizers)
    ablation_results = ablation(splits, "quickprop", args.seed, sizes)

    results = {
        "map": world.name,
        "seed": args.seed,
        "quick": args.quick,
        "n_train_patterns": int(n_patterns),
        "n_test_patterns": int(splits["test"].labels.size),
        "class_counts": balance,
        "config": config.to_dict(),
        "status": str(result.status),
        "epochs": result.epoch,
        "best_epoch": result.best_epoch,
        "train_s": train_s,
        "test_accuracy": accuracy,
        "paper_test_accuracy": PAPER_ACCURACY,
        "confusion": normalised,
        "confusion_counts": counts.tolist(),
        "confusion_order": list(FEATURES),
        "learning_curve": curve,
        "learning_curve_per_pattern": per_pattern,
        "epoch_below_1": first_epoch_below(curve, 1.0),
        "mean_error_threshold": MEAN_ERROR_THRESHOLD,
        "epoch_mean_error_below_threshold": first_epoch_below(per_pattern, MEAN_ERROR_THRESHOLD),
        "optimizers": optimizers,
        "recommended_optimizer": best,
        "ablation": ablation_results,
        "ablation_seeds": sizes.seeds,
    }
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    write_plots(out, results, trainer.model, splits["test"], predicted)
    (out / "report.md").write_text(report(results))
    progress(f"wrote {out / 'results.json'}, report.md and plots")
    return 0


# ------------------------------------------------------------------ plots and report


def write_plots(
    out: Path,
    results: dict,
    model: torch.nn.Module,
    test_set: GridDataset,
    predicted: np.ndarray,
) -> None:
    """learning_curve.png, confusion.png, ablation.png and examples.png in ``out``."""
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    epochs = np.arange(1, len(results["learning_curve"]) + 1)
    ax.semilogy(epochs, results["learning_curve"], label="total error (sum over patterns)")
    ax.semilogy(epochs, results["learning_curve_per_pattern"], label="mean error per pattern")
    ax.axhline(1.0, color="grey", ls="--", lw=0.8)
    ax.set(xlabel="epoch", ylabel="squared error", title="Learning curve (quickprop, Fig. 8)")
    ax.legend()
    fig.savefig(out / "learning_curve.png", dpi=110)

    fig, ax = plt.subplots(figsize=(5, 4.3), constrained_layout=True)
    matrix = np.array([[np.nan if v is None else v for v in row] for row in results["confusion"]])
    image = ax.imshow(matrix, cmap="Blues", vmin=0, vmax=1)
    counts = results["confusion_counts"]
    for r in range(len(FEATURES)):
        for c in range(len(FEATURES)):
            text = "-" if np.isnan(matrix[r, c]) else f"{matrix[r, c]:.2f}\n({counts[r][c]})"
            colour = "white" if not np.isnan(matrix[r, c]) and matrix[r, c] > 0.6 else "black"
            ax.text(c, r, text, ha="center", va="center", fontsize=8, color=colour)
    ax.set_xticks(range(4), FEATURES)
    ax.set_yticks(range(4), FEATURES)
    ax.set(xlabel="true feature", ylabel="percept",
           title=f"Confusion (Table 1), test acc {results['test_accuracy']:.3f}")  # fmt: skip
    fig.colorbar(image, ax=ax, shrink=0.8)
    fig.savefig(out / "confusion.png", dpi=110)

    abl = results["ablation"]
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    for name, label in (("shared_quadrant", "shared quadrant"), ("whole_grid", "whole grid")):
        mean = [abl[name][str(s)]["mean"] for s in abl["sizes"]]
        std = [abl[name][str(s)]["std"] for s in abl["sizes"]]
        ax.errorbar(abl["sizes"], mean, yerr=std, marker="o", capsize=3, label=label)
    ax.axhline(PAPER_ACCURACY, color="grey", ls="--", lw=0.8, label="paper (322/380)")
    ax.set_xscale("log")
    title = f"Decomposition ablation ({results['ablation_seeds']} seeds, mean +- sd)"
    ax.set(xlabel="training quadrant patterns", ylabel="test accuracy", title=title)
    ax.legend()
    fig.savefig(out / "ablation.png", dpi=110)

    _plot_examples(out / "examples.png", test_set, predicted)
    plt.close("all")


def _plot_examples(path: Path, test_set: GridDataset, predicted: np.ndarray) -> None:
    """Six test grids with the net's percept and the oracle's truth per direction (Fig. 9)."""
    count = min(6, len(test_set))
    picks = np.linspace(0, len(test_set) - 1, count).round().astype(int)
    fig, axes = plt.subplots(2, 3, figsize=(11, 7.5), constrained_layout=True)
    places = {"front": (15.5, -1.5, "bottom"), "left": (-1.5, 15.5, "right"),
              "back": (15.5, 32.5, "top"), "right": (32.5, 15.5, "left")}  # fmt: skip
    for ax, index in zip(axes.ravel(), picks, strict=False):
        probability = 1.0 / (1.0 + np.exp(-test_set.grids[index]))
        ax.imshow(1.0 - probability, cmap="gray", vmin=0, vmax=1)
        ax.plot(15.5, 15.5, marker="^", color="tab:blue", ms=8)
        for k, direction in enumerate(("front", "left", "back", "right")):
            x, y, align = places[direction]
            guess, truth = FEATURES[predicted[index, k]], FEATURES[test_set.labels[index, k]]
            colour = "green" if guess == truth else "red"
            text = guess if guess == truth else f"{guess}\n(true {truth})"
            kwargs = {"ha": "center", "va": align} if direction in ("front", "back") else {
                "ha": align, "va": "center"}  # fmt: skip
            ax.text(x, y, text, color=colour, fontsize=8, **kwargs)
        ax.set_xlim(-9, 41)
        ax.set_ylim(40, -8)
        ax.axis("off")
        ax.set_title(f"test grid {index}", fontsize=9)
    fig.suptitle("Test grids (robot faces up; white free, black occupied): net percept, "
                 "red where it differs from the oracle")  # fmt: skip
    fig.savefig(path, dpi=100)


def report(results: dict) -> str:
    """report.md: the numbers, what they mean, and the comparison with the paper."""
    names = list(FEATURES)
    rows = ["| percept \\ true | " + " | ".join(names) + " |", "|---" * 5 + "|"]
    for r, name in enumerate(names):
        cells = ["-" if v is None else f"{v:.2f} ({results['confusion_counts'][r][c]})"
                 for c, v in enumerate(results["confusion"][r])]  # fmt: skip
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    abl = results["ablation"]
    abl_rows = ["| patterns | grids | shared quadrant | whole grid |", "|---|---|---|---|"]
    for size, grids in zip(abl["sizes"], abl["grids"], strict=True):
        s, w = abl["shared_quadrant"][str(size)], abl["whole_grid"][str(size)]
        abl_rows.append(f"| {size} | {grids} | {s['mean']:.3f} +- {s['std']:.3f} | "
                        f"{w['mean']:.3f} +- {w['std']:.3f} |")  # fmt: skip
    opt_rows = ["| optimizer | test accuracy | epoch total error < 1 | runs reaching it | s/run |",
                "|---|---|---|---|---|"]  # fmt: skip
    for name, o in results["optimizers"].items():
        below = "never" if o["epoch_below_1_mean"] is None else f"{o['epoch_below_1_mean']:.0f}"
        accuracy = f"{o['test_accuracy_mean']:.3f} +- {o['test_accuracy_std']:.3f}"
        opt_rows.append(f"| {name} | {accuracy} | {below} | {o['runs_below_1']} | "
                        f"{o['train_s_mean']:.2f} |")  # fmt: skip
    accuracy, paper = results["test_accuracy"], results["paper_test_accuracy"]
    below = results["epoch_below_1"]
    return "\n".join(
        [
            f"# Feature detectors on map '{results['map']}' (seed {results['seed']})",
            "",
            f"Trained on {results['n_train_patterns']} quadrant patterns, tested on "
            f"{results['n_test_patterns']} from a separate route; a third route is the "
            "validation set (early stopping / best epoch), never the test route.",
            f"Class counts: {results['class_counts']}.",
            "",
            f"**Test accuracy {accuracy:.3f}** (quickprop, the paper's optimizer) against the "
            f"paper's {paper:.3f} (322/380): {'better' if accuracy > paper else 'worse'} by "
            f"{abs(accuracy - paper) * 100:.1f} points. Training stopped "
            f"({results['status']}) after {results['epochs']} epochs, {results['train_s']:.2f} s; "
            f"best validation epoch {results['best_epoch']}.",
            "",
            "## Learning curve",
            "The paper's total error is the squared error summed over all outputs and patterns. "
            + (
                f"Here it falls below 1 at epoch {below}."
                if below
                else f"Here it never falls below 1 within {results['epochs']} epochs."
            )
            + f" With {results['n_train_patterns']} patterns a total error of 1 means a mean error "
            f"of {1 / results['n_train_patterns']:.4f} per pattern, i.e. the training set fitted "
            "almost exactly; the per-pattern mean error falls below "
            f"{results['mean_error_threshold']} at epoch "
            f"{results['epoch_mean_error_below_threshold']}. The test accuracy comes from the best "
            "validation epoch, which is usually much earlier: fitting to total error < 1 overfits.",
            "",
            "## Confusion matrix (Table 1: columns true feature, normalised to 1; counts)",
            *rows,
            "",
            "Use it as the navigator's observation model P(percept | true feature). "
            "Most errors are between *undefined* (an obstacle 2-3 m away) and its "
            "neighbours *wall* / *opening*: "
            "that band is defined by a distance threshold the blurred, specular grid shows only "
            "roughly. Doors are rare in wander data and are often seen as walls.",
            "",
            "## Optimizers (same protocol, several seeds)",
            *opt_rows,
            "",
            f"Recommended for the live app: **{results['recommended_optimizer']}** "
            "(the fastest whose mean test accuracy is within max(0.005, sd) of the best).",
            "",
            f"## Ablation: spatial decomposition ({results['ablation_seeds']} seeds, mean +- sd)",
            f"Both nets get the same random grids (optimizer {abl['optimizer']}, early stopping on "
            "the validation route); the shared detector learns from their four quadrants with one "
            "set of weights, the whole-grid net from the grids.",
            *abl_rows,
            "",
            "Plots: learning_curve.png, confusion.png, ablation.png, examples.png.",
            "",
        ]
    )
