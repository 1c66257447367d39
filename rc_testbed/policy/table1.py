"""Table I of the paper: held-out R-squared of the three architectures on one dataset.

All three train on the same episodes and are scored on the same held-out label
frames (the split depends only on the seed; every label frame has the largest
architecture's history), each with its preset's defaults.
"""

from __future__ import annotations

from pathlib import Path

from rc_testbed.atomic import write_json_atomic, write_text_atomic
from rc_testbed.policy.config import ARCHS, TrainConfig, preset
from rc_testbed.policy.train import load_data, train

# R-squared in percent (steering, throttle), image 157 x 157 (OP-CAS paper, Table I).
PAPER_TABLE1 = {"cnn2d": (93, 66), "cnn3d": (98, 92), "lrcn": (89, 38)}
NAMES = {"cnn2d": "2D-CNN, 1 stacked", "cnn3d": "3D-CNN, {n} stacked", "lrcn": "LRCN, {n} stacked"}


def run_table1(
    data,
    out_dir,
    epochs: int = 10,
    preset_name: str = "default",
    device: str = "auto",
    seed: int = 0,
    archs=ARCHS,
    verbose: bool = True,
    **train_kwargs,
) -> dict:
    """Train each architecture into out_dir/<arch>/; write table1.md and table1.json; return the rows.

    train_kwargs: further TrainConfig fields (batch_size, lr, ...), the same for all.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    policies = {arch: preset(arch, preset_name) for arch in archs}
    span = max(p.span for p in policies.values())
    datasets = {}
    rows = []
    for arch, pcfg in policies.items():
        view = (pcfg.input_size, pcfg.crop)
        if view not in datasets:
            datasets[view] = load_data(data, pcfg.input_size, pcfg.crop)
        config = TrainConfig(policy=pcfg, epochs=epochs, seed=seed, min_history_frames=span, **train_kwargs)
        m = train(config, datasets[view], out / arch, device=device, verbose=verbose)
        paper = PAPER_TABLE1[arch]
        rows.append(
            {
                "arch": arch,
                "name": NAMES[arch].format(n=pcfg.n_frames),
                "input_px": pcfg.input_size,
                "r2_steering": m["r2_steering"],
                "r2_throttle": m["r2_throttle"],
                "paper_r2_steering": paper[0] / 100,
                "paper_r2_throttle": paper[1] / 100,
                "val_windows": m["val_windows"],
                "epochs": epochs,
                "run": str(out / arch),
            }
        )
    result = {
        "preset": preset_name,
        "seed": seed,
        "data": str(data) if isinstance(data, (str, Path)) else "in-memory",
        "val_episodes": m["val_episodes"],
        "rows": rows,
    }
    write_json_atomic(out / "table1.json", result)
    write_text_atomic(out / "table1.md", format_table1(result) + "\n")
    return result


def format_table1(result: dict) -> str:
    """Markdown: measured R-squared (%) beside the paper's."""
    lines = [
        f"Table I: R-squared of the architectures (held-out episodes {result['val_episodes']}, "
        f"preset `{result['preset']}`, seed {result['seed']})",
        "",
        "| Architecture | Input (px) | Steering (%) | Throttle (%) | Paper steering (%) | Paper throttle (%) |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['name']} | {r['input_px']} | {100 * r['r2_steering']:.0f} | {100 * r['r2_throttle']:.0f} "
            f"| {100 * r['paper_r2_steering']:.0f} | {100 * r['paper_r2_throttle']:.0f} |"
        )
    lines.append("")
    lines.append("Paper: 157 x 157 px RGB, about 20 minutes of real driving (OP-CAS, Table I).")
    return "\n".join(lines)
