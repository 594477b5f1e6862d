"""Specifications from ground truth (`plans infer --oracle`), optionally corrupted with noise.

The oracle gives exact specifications: every token is the dataset's own, with confidence 1 (the pipeline
without perception errors; not a strict ceiling, since a filter that drops demos can help a network).
With `noise = P > 0` each action and each perception token is corrupted with probability P
(an action becomes another action, a perception bit flips), and confidences mimic a network that
knows when it is unsure: corrupted tokens get a low confidence, clean tokens a high one. That lets the
filters be exercised, and compared, without a trained network (docs/specs.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plans_py.data.dataset import Dataset
from plans_py.formats.specs import DemoSpec, ProgramSpec, SpecsWriter, exact_demo_spec
from plans_py.identity import dataset_identity
from plans_py.runtime.provenance import provenance

# Confidence ranges of noisy specs: [low, high). Corrupted actions stay below the action threshold
# (0.98) and corrupted perceptions below the static perception threshold (0.9); clean tokens are
# above both, so static filtering removes exactly the corrupted demonstrations, and dynamic
# filtering ranks them last.
CLEAN_CONFIDENCE = (0.99, 1.0)
CORRUPT_ACTION_CONFIDENCE = (0.4, 0.95)
CORRUPT_PERCEPTION_CONFIDENCE = (0.4, 0.85)


def noisy_demo_spec(
    demo_index: int, actions: list[int], perceptions: np.ndarray, num_actions: int, noise: float,
    rng: np.random.Generator,
) -> DemoSpec:
    acts = np.asarray(actions, dtype=np.int64)
    pers = np.asarray(perceptions, dtype=bool).copy()
    act_conf = rng.uniform(*CLEAN_CONFIDENCE, size=acts.shape)
    per_conf = rng.uniform(*CLEAN_CONFIDENCE, size=pers.shape)
    hit = rng.random(acts.shape) < noise
    if hit.any():
        # Another action, uniformly among the num_actions - 1 others.
        acts[hit] = (acts[hit] + rng.integers(1, num_actions, size=int(hit.sum()))) % num_actions
        act_conf[hit] = rng.uniform(*CORRUPT_ACTION_CONFIDENCE, size=int(hit.sum()))
    flip = rng.random(pers.shape) < noise
    if flip.any():
        pers[flip] = ~pers[flip]
        per_conf[flip] = rng.uniform(*CORRUPT_PERCEPTION_CONFIDENCE, size=int(flip.sum()))
    return DemoSpec(demo_index, tuple(int(a) for a in acts), act_conf, pers, per_conf)


def oracle_specs(
    dataset_dir: str | Path, out: str | Path, split: str = "test", k: int | None = None,
    noise: float = 0.0, seed: int = 0, progress=None,
) -> dict:
    """Write specs.h5 from the ground truth of `split`; returns a summary dict."""
    if not 0.0 <= noise < 1.0:
        raise ValueError(f"--noise must lie in [0, 1), got {noise}")
    rng = np.random.default_rng(seed)
    corrupted_demos = 0
    total_demos = 0
    with Dataset(dataset_dir) as dataset:
        ids = dataset.split(split)
        num_seen = dataset.num_seen
        if k is not None and not 1 <= k <= num_seen:
            raise ValueError(f"--k must lie in 1..{num_seen} (seen demonstrations per program), got {k}")
        k = num_seen if k is None else k
        vocab = dataset.vocab
        source = "oracle" if noise == 0 else f"oracle+noise({noise},seed={seed})"
        prov = provenance("plans infer --oracle", dataset=str(dataset_dir), split=split, k=k, noise=noise, seed=seed)
        identity = dataset_identity(dataset_dir)
        with SpecsWriter(out, dataset.env, k, source, vocab.num_actions, vocab.num_perceptions, prov,
                         dataset_identity=identity) as writer:
            for done, program_id in enumerate(ids, 1):
                seen = dataset.record(program_id, with_states=False).seen
                demos = []
                for j in range(k):
                    actions = seen.demo_actions(j)
                    perceptions = np.asarray(seen.demo_perceptions(j), dtype=bool)
                    if noise > 0:
                        demo = noisy_demo_spec(j, actions, perceptions, vocab.num_actions, noise, rng)
                        corrupted_demos += demo.actions != tuple(actions) or bool(
                            (demo.perceptions != perceptions).any())
                    else:
                        demo = exact_demo_spec(j, actions, perceptions)
                    total_demos += 1
                    demos.append(demo)
                writer.write(ProgramSpec(program_id, tuple(demos)))
                if progress is not None:
                    progress(done)
    # The same spec-quality figure as a network's specs report (neural/infer.py), so both can be plotted
    # on one axis.
    exact = 1 - corrupted_demos / total_demos if total_demos else None
    return {"out": str(out), "programs": len(ids), "k": k, "split": split, "source": source,
            "demos": total_demos, "corrupted_demos": corrupted_demos, "exact_demo_fraction": exact}
