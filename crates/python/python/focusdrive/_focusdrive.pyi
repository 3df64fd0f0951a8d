"""Type stubs of the compiled part of `focusdrive` (the Rust crate focusdrive-py)."""

from os import PathLike
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "Scene",
    "Scorer",
    "Batch",
    "read_scenes",
    "read_trajectories",
    "kld",
    "cc",
    "sim",
    "nss",
    "auc_j",
    "auc_b",
    "evaluate",
    "evaluate_many",
    "dataset_means",
    "read_map",
    "evaluate_dirs",
    "parse_planning",
    "validate_sample",
    "read_split_tokens",
    "__version__",
]

__version__: str

_ArrayLike = npt.ArrayLike
_FloatArray = npt.NDArray[np.float64]
_Path = Union[str, PathLike]

# ------------------------------------------------------------------ focusdrive.pdm
@final
class Scene:
    """A PDM scene, validated and prepared for scoring; its baselines are cached per version."""

    def __new__(cls, scene: Union[str, Mapping[str, Any]]) -> "Scene": ...
    @property
    def token(self) -> str: ...
    @property
    def log_name(self) -> str: ...
    @property
    def timestamp_us(self) -> int: ...
    @property
    def scene_type(self) -> str: ...
    @property
    def num_frames(self) -> int: ...
    def to_json(self) -> str: ...

@final
class Scorer:
    """PDMS ("v1") or EPDMS ("v2"), the v2 human-agent filter, the pre-#151 aggregation."""

    def __new__(cls, version: str = "v2", *, human_filter: bool = True, pre_151: bool = False) -> "Scorer": ...
    @property
    def version(self) -> str: ...
    @property
    def human_filter(self) -> bool: ...
    @property
    def pre_151(self) -> bool: ...
    @property
    def columns(self) -> List[str]: ...
    def score(
        self,
        scene: Scene,
        poses: _ArrayLike,
        *,
        interval: float = 0.5,
        horizon: Optional[float] = 4.0,
        details: bool = False,
    ) -> Dict[str, Any]: ...
    def score_group(
        self, scene: Scene, proposals: _ArrayLike, *, interval: float = 0.5, horizon: Optional[float] = 4.0
    ) -> Dict[str, _FloatArray]: ...
    def score_batch(
        self,
        scenes: Sequence[Scene],
        trajectories: Union[Sequence[Optional[_ArrayLike]], Mapping[str, _ArrayLike]],
        *,
        interval: float = 0.5,
        horizon: Optional[float] = 4.0,
    ) -> Batch: ...
    def rewards(
        self,
        scenes: Sequence[Scene],
        completions: Sequence[str],
        *,
        column: Optional[str] = None,
        failure: float = 0.0,
        interval: float = 0.5,
        horizon: Optional[float] = 4.0,
    ) -> _FloatArray: ...

@final
class Batch:
    """Scored rows of a batch, in the scenes' order."""

    def __len__(self) -> int: ...
    @property
    def version(self) -> str: ...
    def rows(self) -> List[Dict[str, Any]]: ...
    def column(self, name: str) -> _FloatArray: ...
    def errors(self) -> Dict[str, str]: ...
    def summary_dict(self) -> Dict[str, Any]: ...
    def table(self) -> str: ...

def read_scenes(path: _Path) -> List[Scene]: ...
def read_trajectories(path: _Path) -> Dict[str, _FloatArray]: ...

# ------------------------------------------------------------------ focusdrive.metrics
def kld(pred: _ArrayLike, gt: _ArrayLike) -> float: ...
def cc(pred: _ArrayLike, gt: _ArrayLike) -> float: ...
def sim(pred: _ArrayLike, gt: _ArrayLike, *, variant: str = "benchmark") -> float: ...
def nss(pred: _ArrayLike, gt: _ArrayLike) -> float: ...
def auc_j(pred: _ArrayLike, gt: _ArrayLike) -> float: ...
def auc_b(pred: _ArrayLike, gt: _ArrayLike, *, seed: int = 0, splits: int = 100, variant: str = "benchmark") -> float: ...
def evaluate(
    pred: _ArrayLike, gt: _ArrayLike, *, seed: int = 0, splits: int = 100, variant: str = "benchmark"
) -> Dict[str, float]: ...
def evaluate_many(
    preds: Sequence[_ArrayLike], gts: Sequence[_ArrayLike], *, seed: int = 0, splits: int = 100, variant: str = "benchmark"
) -> Dict[str, _FloatArray]: ...
def dataset_means(scores: Sequence[Mapping[str, float]]) -> Dict[str, Any]: ...
def read_map(path: _Path, *, size: Optional[Tuple[int, int]] = (256, 256)) -> npt.NDArray[np.float32]: ...
def evaluate_dirs(
    pred: _Path,
    gt: _Path,
    *,
    groups: Union[None, _Path, Mapping[str, str]] = None,
    seed: int = 0,
    size: Optional[Tuple[int, int]] = (256, 256),
    variant: str = "benchmark",
    allow_missing: bool = False,
) -> Dict[str, Any]: ...

# ------------------------------------------------------------------ focusdrive.format
def parse_planning(text: str) -> Dict[str, Any]: ...

# ------------------------------------------------------------------ focusdrive.navsim (exporter checks)
def validate_sample(line: str) -> None: ...
def read_split_tokens(split: _Path) -> List[str]: ...
