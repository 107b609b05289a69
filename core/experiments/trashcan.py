"""``pavlov experiment trashcan``: multi-output vs single-output trash-can nets (section 4.2).

Collects camera images in the Lab (the can at a random one of its positions, fresh lighting
per image, about half aimed at the can), converts them to the 400 yellow inputs and trains
the multi-output :class:`~core.learn.networks.TrashCanNet` and the six
:class:`~core.learn.networks.SingleOutputNets` on the same data over several seeds, with
early stopping on a separate validation set. Writes ``DIR/results.json``, ``DIR/report.md``,
``learning_curves.png`` (the paper's Figure 13) and ``samples.png`` (Figure 12).

    python -c "from core.experiments import trashcan; trashcan.main(['--out', 'DIR'])"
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
from core.experiments.datasets import CameraDataset, collect_camera  # noqa: E402
from core.learn import TrainConfig, Trainer, predict_trashcan  # noqa: E402
from core.learn.networks import TRASHCAN_OUTPUTS  # noqa: E402
from core.learn.tasks import TASKS, evaluate_batched  # noqa: E402
from core.world import load_world  # noqa: E402

MODELS: dict[str, str] = {"multi_output": "trashcan", "single_output": "single_output"}
"""Result key -> model name of :data:`core.learn.networks.MODELS`."""
OPTIMIZER, LEARNING_RATE, HIDDEN = "quickprop", 0.05, 16


@dataclass(frozen=True)
class Sizes:
    """Images and training per run (the full run or ``--quick``)."""

    n_train: int = 400
    n_val: int = 150
    n_test: int = 400
    epochs: int = 400
    patience: int = 50
    seeds: int = 5


QUICK = Sizes(n_train=40, n_val=20, n_test=30, epochs=15, patience=5, seeds=2)


def progress(message: str) -> None:
    """One progress line on stderr."""
    print(f"[trashcan] {message}", file=sys.stderr, flush=True)


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="pavlov experiment trashcan", description=__doc__)
    parser.add_argument("--map", default=None, help="map JSON file (default: built-in office)")
    parser.add_argument(
        "--seed", type=arg_types.seed, default=0, help="seeds images, splits and nets"
    )
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--quick", action="store_true", help="tiny run (tests)")
    return parser.parse_args(argv)


def train_one(
    model: str, seed: int, splits: dict[str, CameraDataset], sizes: Sizes
) -> dict[str, object]:
    """Train one net; returns its test measures and per-epoch curves (test set watched, not
    used: early stopping and the kept weights come from the validation set)."""
    config = TrainConfig(model=model, optimizer=OPTIMIZER, lr=LEARNING_RATE, hidden=HIDDEN,
                         epochs=sizes.epochs, patience=sizes.patience, seed=seed)  # fmt: skip
    test = splits["test"]
    test_x, test_y = torch.from_numpy(test.inputs), torch.from_numpy(test.labels)
    train, val = splits["train"], splits["val"]
    trainer = Trainer(config, train.inputs, train.labels,
                      val_inputs=val.inputs, val_targets=val.labels)  # fmt: skip
    test_curve: list[float] = []
    trainer.callbacks.append(
        lambda _: test_curve.append(
            evaluate_batched(TASKS["trashcan"], trainer.model, test_x, test_y).accuracy
        )
    )
    start = time.perf_counter()
    result = trainer.run()
    seconds = time.perf_counter() - start
    on, _ = predict_trashcan(trainer.model, test.inputs)
    correct = on == (test.labels > 0.5)
    return {
        "test_accuracy": float(correct.all(axis=1).mean()),
        "output_accuracy": correct.mean(axis=0).tolist(),
        "best_epoch": result.best_epoch,
        "epochs": result.epoch,
        "train_s": seconds,
        "train_error_curve": [m.train_total_error for m in result.history],
        "test_accuracy_curve": test_curve,
        "predicted": on,
    }


def summarise(runs: list[dict[str, object]]) -> dict[str, object]:
    """Mean and spread over seeds of one model's runs."""
    accuracy = np.array([r["test_accuracy"] for r in runs])
    outputs = np.array([r["output_accuracy"] for r in runs])
    best = np.array([r["best_epoch"] for r in runs], dtype=float)
    return {
        "test_accuracy_mean": float(accuracy.mean()),
        "test_accuracy_std": float(accuracy.std()),
        "test_accuracy_runs": [float(a) for a in accuracy],
        "output_accuracy_mean": dict(
            zip(TRASHCAN_OUTPUTS, outputs.mean(axis=0).tolist(), strict=True)
        ),  # fmt: skip
        "epochs_to_converge_mean": float(best.mean()),
        "epochs_to_converge_std": float(best.std()),
        "epochs_run_mean": float(np.mean([r["epochs"] for r in runs])),
        "train_s_mean": float(np.mean([r["train_s"] for r in runs])),
    }


def main(argv: list[str] | None = None) -> int:
    """Run the experiment; returns 0. See the module docstring."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    torch.set_num_threads(1)
    sizes = QUICK if args.quick else Sizes()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    world = load_world(args.map)
    image_seeds = np.random.SeedSequence([args.seed, 7]).generate_state(3)
    counts = {"train": sizes.n_train, "val": sizes.n_val, "test": sizes.n_test}
    progress(f"map {world.name!r}: rendering {counts} camera images")
    splits = {split: collect_camera(world, seed=int(s), n_images=n)
              for (split, n), s in zip(counts.items(), image_seeds, strict=True)}  # fmt: skip
    label_rates = {
        split: dict(
            zip(
                TRASHCAN_OUTPUTS,
                np.round(d.labels.mean(axis=0, dtype=np.float64), 3).tolist(),
                strict=True,
            )
        )
        for split, d in splits.items()
    }
    progress(f"label rates {label_rates}")
    runs: dict[str, list[dict[str, object]]] = {key: [] for key in MODELS}
    for k in range(sizes.seeds):
        for key, model in MODELS.items():
            run = train_one(model, args.seed + k, splits, sizes)
            runs[key].append(run)
            progress(f"seed {k} {key}: test accuracy {run['test_accuracy']:.3f}, "
                     f"best epoch {run['best_epoch']}, {run['train_s']:.2f} s")  # fmt: skip
    summary = {key: summarise(value) for key, value in runs.items()}
    results = {
        "map": world.name,
        "seed": args.seed,
        "quick": args.quick,
        "seeds": sizes.seeds,
        "optimizer": OPTIMIZER,
        "hidden": HIDDEN,
        "n_images": counts,
        "label_rates": label_rates,
        "visible_fraction_test": float((splits["test"].labels.sum(axis=1) > 0).mean()),
        "multi_output_test_accuracy": summary["multi_output"]["test_accuracy_mean"],
        "single_output_test_accuracy": summary["single_output"]["test_accuracy_mean"],
        "multi_output_output_accuracy": summary["multi_output"]["output_accuracy_mean"],
        "single_output_output_accuracy": summary["single_output"]["output_accuracy_mean"],
        "multi_output_epochs_to_converge": summary["multi_output"]["epochs_to_converge_mean"],
        "single_output_epochs_to_converge": summary["single_output"]["epochs_to_converge_mean"],
        "models": summary,
    }
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    plot_curves(out / "learning_curves.png", runs)
    plot_samples(out / "samples.png", splits["test"], runs["multi_output"][0]["predicted"])
    (out / "report.md").write_text(report(results))
    plt.close("all")
    progress(f"wrote {out / 'results.json'}, report.md and plots")
    return 0


def _padded(curves: list[list[float]]) -> np.ndarray:
    """Stack curves of different lengths, holding each one's last value."""
    length = max(len(c) for c in curves)
    return np.array([c + [c[-1]] * (length - len(c)) for c in curves])


def plot_curves(path: Path, runs: dict[str, list[dict[str, object]]]) -> None:
    """Figure 13: training error and test accuracy per epoch, mean over seeds."""
    fig, (ax_error, ax_test) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for key, label in (("multi_output", "multi-output net"), ("single_output", "6 single nets")):
        errors = _padded([r["train_error_curve"] for r in runs[key]]).mean(axis=0)
        accuracy = _padded([r["test_accuracy_curve"] for r in runs[key]]).mean(axis=0)
        epochs = np.arange(1, errors.size + 1)
        ax_error.semilogy(epochs, errors, label=label)
        ax_test.plot(epochs, accuracy, label=label)
    ax_error.set(xlabel="epoch", ylabel="total training error", title="Training error")
    ax_test.set(xlabel="epoch", ylabel="test accuracy (all 6 outputs right)",
                title="Test accuracy (Fig. 13)")  # fmt: skip
    ax_error.legend()
    ax_test.legend()
    fig.savefig(path, dpi=110)


def plot_samples(path: Path, test: CameraDataset, predicted: np.ndarray) -> None:
    """Figure 12: test images with the net's labels (those on), truth below."""
    visible = np.flatnonzero(test.labels.sum(axis=1) > 0)
    hidden = np.flatnonzero(test.labels.sum(axis=1) == 0)
    picks = np.concatenate([visible[:6], hidden[:2]])[:8]
    fig, axes = plt.subplots(2, 4, figsize=(12, 6.8), constrained_layout=True)
    for ax, index in zip(axes.ravel(), picks, strict=False):
        ax.imshow(test.images[index])
        net = [n for n, on in zip(TRASHCAN_OUTPUTS, predicted[index], strict=True) if on]
        true = [n for n, on in zip(TRASHCAN_OUTPUTS, test.labels[index] > 0.5, strict=True) if on]
        colour = "green" if net == true else "red"
        ax.set_title(f"net: {', '.join(net) or 'no can'}", color=colour, fontsize=9)
        ax.set_xlabel(f"true: {', '.join(true) or 'no can'}", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes.ravel()[len(picks) :]:
        ax.axis("off")
    fig.suptitle("Test images with the multi-output net's labels (Fig. 12)")
    fig.savefig(path, dpi=100)


def report(results: dict) -> str:
    """report.md: the numbers and the comparison with the paper."""
    rows = ["| output | multi-output | single-output |", "|---|---|---|"]
    for name in TRASHCAN_OUTPUTS:
        rows.append(f"| {name} | {results['multi_output_output_accuracy'][name]:.3f} | "
                    f"{results['single_output_output_accuracy'][name]:.3f} |")  # fmt: skip
    models = results["models"]
    lines = [
        f"# Trash-can finder on map '{results['map']}' (seed {results['seed']}, "
        f"{results['seeds']} seeds)",
        "",
        f"Images: {results['n_images']}; fraction of test images showing the can "
        f"{results['visible_fraction_test']:.2f}. Label rates: {results['label_rates']}.",
        f"Optimizer {results['optimizer']}, {results['hidden']} hidden units per net, early "
        "stopping on a separate validation set.",
        "",
        "| model | test accuracy (all 6 right) | epochs to converge (best val epoch) | s/run |",
        "|---|---|---|---|",
    ]
    for key in ("multi_output", "single_output"):
        m = models[key]
        lines.append(f"| {key} | {m['test_accuracy_mean']:.3f} +- {m['test_accuracy_std']:.3f} "
                     f"| {m['epochs_to_converge_mean']:.1f} +- {m['epochs_to_converge_std']:.1f} "
                     f"| {m['train_s_mean']:.2f} |")  # fmt: skip
    multi, single = results["multi_output_test_accuracy"], results["single_output_test_accuracy"]
    spread = (
        models["multi_output"]["test_accuracy_std"] + models["single_output"]["test_accuracy_std"]
    )
    lines += [
        "",
        "Per-output test accuracy:",
        *rows,
        "",
        "The paper found the multi-output net slower to converge but better on test data. "
        f"Here: multi-output {multi:.3f} vs single-output {single:.3f}; "
        + (
            "the difference is within the seed spread."
            if abs(multi - single) <= spread
            else f"the {'multi' if multi > single else 'single'}-output nets are better."
        )
        + " Likely error sources (not separately measured): images near the label thresholds "
        "(bearing 10-15 degrees, distance 1.2 and 2.5 m), where one subsampled yellow column "
        "decides the label, and distant cans that the one-in-five subsampling nearly misses.",
        "",
        "Plots: learning_curves.png (Fig. 13), samples.png (Fig. 12).",
        "",
    ]
    return "\n".join(lines)
