"""The demo's results, typed: what each stage returns and records (the `result` of OUT/<stage>/stage.json) and what
OUT/results.json holds, which the report, the terminal summary and docs/results.md's generated table read.

The files keep their JSON form, key for key: `load` reads a stage's record into its class and `load_results`
results.json into DemoResults, refusing a key the class does not declare (rather than dropping it on the next
write) and one it lacks (unless a default says which older stages lack it); `dump` writes either back. Parts that
the demo passes on without reading them stay mappings: the evaluation's per-site and per-orientation groups, the
few-shot curve's runs (vinetrain.experiments.few_shot reads them), the simulation's settings, and the export's
parity record, whose class lives beside torch (vinetrain.export.parity), which reading results must not import.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from vinetrain.bench.run import Row
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_json

T = TypeVar("T")

# A key that a stage writes only sometimes (or that older stages lack), never as null: left out of the JSON when
# None. A key written as null stays a plain field.
_OPTIONAL = {"optional": True}


def optional(default: Any = None) -> Any:
    return field(default=default, metadata=_OPTIONAL)


@dataclass(frozen=True, kw_only=True)
class SynthResult:
    sites: list[str]
    frames_per_site: int


@dataclass(frozen=True, kw_only=True)
class AnnotateResult:
    rough: float  # mean IoU against the synthetic truth of the unrefined polygons
    refined: float
    images: int


@dataclass(frozen=True, kw_only=True)
class DatasetResult:
    train: int
    val: int
    test: int


@dataclass(frozen=True, kw_only=True)
class TrainResult:
    model: str | None = optional()  # absent from an older vinetrain's stage
    epochs: int
    best_epoch: int
    stopped: str
    images_per_second: float
    best: str


@dataclass(frozen=True, kw_only=True)
class Metrics:
    """vinetrain evaluate's metrics.json (vinetrain.core.metrics.summarize, with the groups)."""

    iou: float
    pixel_accuracy: float | None
    precision_at_iou: dict[str, float | None]
    per_site: dict[str, dict[str, Any]]
    per_orientation: dict[str, dict[str, Any]]
    n_images: int
    empty_truth: dict[str, Any]


@dataclass(frozen=True, kw_only=True)
class FewShotResult:
    """few_shot.json of vinetrain.experiments.few_shot, with the stage's settings."""

    site: str
    pool: int
    test: int
    steps: int
    counts: list[int]
    pretrained: str
    curve: dict[str, dict[str, dict[str, Any]]]  # "pretrained" | "scratch" -> count -> run
    zero_shot: dict[str, float]
    baseline: dict[str, Any]
    selection: dict[str, Any] | None = optional()  # when pre-annotate's selection was measured (draws > 0)
    goal: dict[str, Any]
    imagenet: str
    minutes: float
    fine_tune_minutes: float
    settings: dict[str, Any]  # FewShotSettings' fields


@dataclass(frozen=True, kw_only=True)
class RealRun:
    frames: list[str]
    scored_on: list[str]
    lr: float  # of the fine-tune
    lr_choice: dict[str, dict[str, float]]  # lr -> leave-one-out IoUs it was chosen by; empty: one lr given
    pretrained_on_these: dict[str, Any]  # IoU, pixel accuracy and steering of the network as trained
    fine_tuned: dict[str, Any]


@dataclass(frozen=True, kw_only=True)
class RealRowsResult:
    """real_rows.json of vinetrain.experiments.real_rows."""

    folder: str
    frames: int
    pretrained: str
    zero_shot: dict[str, Any]
    fine_tuned: dict[str, RealRun]  # by the number of frames fine-tuned on


@dataclass(frozen=True, kw_only=True)
class NetworkSize:
    parameters: int
    macs: int
    file_mb: float
    sparsity: float
    val_iou: float
    val_pixel_accuracy: float
    ort_latency_ms: float | None


@dataclass(frozen=True, kw_only=True)
class PruneResult:
    """pruned.report.json of vinetrain prune, and the pruned network on the test split."""

    source: str
    method: str
    ratio: float
    channels_removed: float
    finetune_epochs: int
    before: NetworkSize
    after: NetworkSize
    test_iou: float
    test_pixel_accuracy: float | None


@dataclass(frozen=True, kw_only=True)
class ExportResult:
    size_mb: float
    parity: dict[str, Any]  # vinetrain.export.parity.Parity's fields
    test_iou: float | None


@dataclass(frozen=True, kw_only=True)
class BenchResult:
    rows: list[Row]


@dataclass(frozen=True, kw_only=True)
class Table2Row:
    """One camera orientation of vinetrain control-eval (vinetrain.control.run.table2); None: every frame faulted."""

    abscissa_mean: float | None
    abscissa_std: float | None
    v_x_mean: float | None
    v_x_std: float | None
    w_z_mean: float | None
    w_z_std: float | None
    fault_rate: float
    frames: int
    mask_width: int


@dataclass(frozen=True, kw_only=True)
class LoopSummary:
    """vinetrain simulate's summary (vinetrain.sim.loop.SimResult.summary)."""

    mae_m: float
    mae_std_m: float | None  # None from one seed
    fault_rate: float
    completed: int
    trials: int
    driven_m: float
    world: str
    layout: str
    controller: str
    model: str
    seeds: list[int]
    mae_per_seed_m: list[float]
    mae_per_trial_m: list[float]
    paper_mae_m: float
    settings: dict[str, Any]


@dataclass(frozen=True, kw_only=True)
class LayoutRow:
    """One row of vinetrain.sim.matrix.closed_loop_matrix."""

    layout: str
    controller: str
    world: str
    masks: str
    mae_m: float
    mae_std_m: float | None
    completed: int
    trials: int
    fault_rate: float


@dataclass(frozen=True, kw_only=True)
class LayoutsResult:
    rows: list[LayoutRow]


@dataclass(frozen=True, kw_only=True)
class VegindexRow:
    """One row of vinetrain vegindex's stats.csv."""

    image: str
    canopy_share: float
    index: str
    mean: float | None
    std: float | None
    p10: float | None
    p50: float | None
    p90: float | None


@dataclass(frozen=True, kw_only=True)
class VegindexResult:
    rows: list[VegindexRow]


@dataclass(frozen=True, kw_only=True)
class PaperFigures:
    iou: float
    pixel_accuracy: float
    precision_at_iou: dict[str, float]


@dataclass(frozen=True, kw_only=True)
class DemoResults:
    """OUT/results.json: the run's sites and settings, every stage's result, its seconds, the paper's figures."""

    train_site: str  # the training sites, comma-separated
    test_site: str
    config: dict[str, Any]  # DemoConfig's fields as that run had them
    synth: SynthResult
    annotate: AnnotateResult
    dataset: DatasetResult
    train: TrainResult
    evaluate: Metrics
    few_shot: FewShotResult
    real_rows: RealRowsResult | None = optional()  # with `real` only
    prune: PruneResult
    export: dict[str, ExportResult]  # by file name
    bench: BenchResult
    control: dict[str, Table2Row]  # by camera orientation
    simulate: dict[str, LoopSummary]  # "<world>_model" | "<world>_oracle"
    layouts: LayoutsResult
    vegindex: VegindexResult
    seconds_per_stage: dict[str, float]
    paper: PaperFigures


def stage_types() -> dict[str, Any]:
    """Each stage's result type by the stage's name: DemoResults' field of that name (and its other fields)."""
    return typing.get_type_hints(DemoResults)


def load(kind: type[T], data: object, where: str) -> T:
    """`data` (parsed JSON) as a `kind`, a class of this module; `where` names it in an error."""
    return _convert(kind, data, where)


def load_results(source: str | Path | dict[str, Any]) -> DemoResults:
    """A demo's results.json (its path, or its contents) as DemoResults."""
    data = read_json(source) if isinstance(source, str | Path) else source
    return load(DemoResults, data, str(source) if isinstance(source, str | Path) else "results")


def dump(result: object) -> Any:
    """The JSON form of `result` (a class of this module, or a list or mapping of them), as `load` reads it."""
    if dataclasses.is_dataclass(result) and not isinstance(result, type):
        return {f.name: dump(getattr(result, f.name)) for f in dataclasses.fields(result)
                if not (f.metadata.get("optional") and getattr(result, f.name) is None)}
    if isinstance(result, dict):
        return {key: dump(value) for key, value in result.items()}
    if isinstance(result, list | tuple):
        return [dump(value) for value in result]
    return result


def _convert(annotation: Any, data: object, where: str) -> Any:
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        return _record(annotation, data, where)
    if origin in (typing.Union, types.UnionType):
        if data is None and type(None) in args:
            return None
        inner = [arg for arg in args if arg is not type(None)]
        return _convert(inner[0], data, where) if len(inner) == 1 else data
    if origin is dict:
        if not isinstance(data, dict):
            raise VinetrainError(f"{where}: expected a mapping, got {data!r:.60}")
        return {key: _convert(args[1], value, f"{where}.{key}") for key, value in data.items()}
    if origin is list:
        if not isinstance(data, list):
            raise VinetrainError(f"{where}: expected a list, got {data!r:.60}")
        return [_convert(args[0], value, f"{where}[{index}]") for index, value in enumerate(data)]
    return data  # a number, text or Any: as JSON has it


def _record(kind: type, data: object, where: str) -> Any:
    if not isinstance(data, dict):
        raise VinetrainError(f"{where}: expected a mapping, got {data!r:.60}")
    fields = {f.name: f for f in dataclasses.fields(kind)}
    unknown = sorted(set(data) - set(fields))
    missing = [name for name, f in fields.items() if name not in data and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if unknown or missing:
        raise VinetrainError(f"{where}: not the {kind.__name__} this vinetrain writes"
                             + (f"; unknown {', '.join(unknown)}" if unknown else "")
                             + (f"; lacks {', '.join(missing)}" if missing else ""))
    hints = typing.get_type_hints(kind)
    return kind(**{name: _convert(hints[name], value, f"{where}.{name}") for name, value in data.items()})
