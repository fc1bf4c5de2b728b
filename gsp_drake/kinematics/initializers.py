"""Learned initial guesses for the forward-kinematics solve: leg lengths -> dual quaternion.

``SvrInitializer`` is the paper's: one RBF-kernel SVR (scikit-learn) per dual-quaternion
component, trained on inverse-kinematics data over a ``Workspace``. ``MlpInitializer`` is the
paper's comparison network (15-10 tanh, linear output). ``HomeInitializer`` always guesses the
home pose. Trained models are stored as plain arrays in ``.npz`` files (loaded with
``allow_pickle=False``) together with the geometry and workspace they were trained for.
"""

import dataclasses
import json
import os
import sys
import time
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from tqdm import tqdm

from gsp_drake.geometry import GspGeometry
from gsp_drake.kinematics.poses import dual_quaternion, inverse_kinematics
from gsp_drake.kinematics.workspace import Workspace, sample_poses
from gsp_drake.resources import model_file

FORMAT_VERSION = 1
# About how long training the default parameters takes (s): the shipped models' own
# training_seconds were 27 and 26; a newcomer's laptop measured 42 for the SVR.
TRAINING_SECONDS = {"svr": 40.0, "mlp": 30.0}


def cache_dir() -> Path:
    """Where trained initializers are cached: $GSP_DRAKE_CACHE, else
    $XDG_CACHE_HOME/gsp-drake, else ~/.cache/gsp-drake."""
    if os.environ.get("GSP_DRAKE_CACHE"):
        return Path(os.environ["GSP_DRAKE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "gsp-drake"


@dataclasses.dataclass(frozen=True)
class SvrParameters:
    """SVR hyper-parameters, shared by the eight component models (so that one kernel
    evaluation serves all of them). ``gamma`` acts on standardised leg lengths, ``epsilon`` on
    standardised outputs. The defaults are the cross-validated choice recorded in
    models/initializers/svr_cross_validation.json (scripts/train_initializers.py --cv)."""

    gamma: float = 0.01
    C: float = 300.0
    epsilon: float = 1e-3
    samples: int = 1000


@dataclasses.dataclass(frozen=True)
class MlpParameters:
    """MLP hyper-parameters: the hidden layers' widths, the training poses, the most L-BFGS
    iterations and the L2 penalty."""

    hidden_layers: tuple[int, ...] = (15, 10)
    samples: int = 4000
    max_iter: int = 3000
    alpha: float = 1e-6


class _Standardised:
    """Input and output scaling shared by the learned initializers."""

    def __init__(self, x_mean: np.ndarray, x_scale: np.ndarray, y_mean: np.ndarray,
                 y_scale: np.ndarray) -> None:
        self.x_mean, self.x_scale = x_mean, x_scale
        self.y_mean, self.y_scale = y_mean, y_scale

    @classmethod
    def fit(cls, X: np.ndarray, Y: np.ndarray) -> "_Standardised":
        return cls(X.mean(0), X.std(0), Y.mean(0), Y.std(0))

    def arrays(self) -> dict[str, np.ndarray]:
        return dict(x_mean=self.x_mean, x_scale=self.x_scale, y_mean=self.y_mean,
                    y_scale=self.y_scale)


class Initializer:
    """Base: ``guess(r)`` maps true leg lengths (6,) or (N, 6), what IK gives and the
    learned ones were trained on (readings + ``leg_reading_offsets``), to dual quaternions
    (8,) or (N, 8)."""

    name = "base"
    array_names: tuple[str, ...] = ()

    def __init__(self, geometry: GspGeometry) -> None:
        self.geometry = geometry

    def guess(self, r: ArrayLike) -> np.ndarray:
        """Dual quaternions (8,) or (N, 8) for true leg lengths (6,) or (N, 6)."""
        raise NotImplementedError

    def check_geometry(self, geometry: GspGeometry) -> None:
        """Raises ValueError if this initializer was trained for another geometry."""
        if geometry != self.geometry:
            raise ValueError(
                f"the {self.name} initializer was trained for the geometry with fingerprint "
                f"{self.geometry.fingerprint()}, not for this one ({geometry.fingerprint()}): "
                "train one for this geometry (ForwardKinematics does it on first use)")


class HomeInitializer(Initializer):
    """Always guesses the home pose."""

    name = "home"

    def __init__(self, geometry: GspGeometry) -> None:
        super().__init__(geometry)
        self._rho = dual_quaternion(geometry.home_position, geometry.home_quaternion)

    def guess(self, r: ArrayLike) -> np.ndarray:
        r = np.asarray(r)
        return np.broadcast_to(self._rho, r.shape[:-1] + (8,)).copy()


class _LearnedInitializer(Initializer):
    """Common storage for the learned initializers."""

    def __init__(self, geometry: GspGeometry, workspace: Workspace, scaling: _Standardised,
                 arrays: Mapping[str, ArrayLike], info: Mapping[str, Any]) -> None:
        super().__init__(geometry)
        self.workspace = workspace
        self.scaling = scaling
        self.info = dict(info)
        missing = set(self.array_names) - set(arrays)
        if missing:
            raise ValueError(f"a {self.name} initializer needs the arrays {sorted(missing)}")
        self.arrays = {key: np.asarray(arrays[key]) for key in self.array_names}

    def save(self, path: str | Path) -> None:
        """Writes the model, its geometry and workspace to an .npz file (atomically)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        # Any: numpy's stub would match a ** of arrays against savez's allow_pickle (a bool).
        scaling: dict[str, Any] = self.scaling.arrays()
        arrays: dict[str, Any] = self.arrays
        np.savez(
            tmp,
            format_version=np.array(FORMAT_VERSION),
            kind=np.array(self.name),
            geometry=self.geometry.arrays(),
            geometry_json=np.array(json.dumps(self.geometry.to_dict())),
            workspace=self.workspace.arrays(),
            info_json=np.array(json.dumps(self.info)),
            **scaling,
            **arrays,
        )
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | Path, geometry: GspGeometry | None = None) -> "_LearnedInitializer":
        """Loads a saved initializer; with ``geometry``, refuses one trained for another."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                stored = {key: data[key] for key in data.files}
        except (OSError, ValueError) as error:
            raise ValueError(f"cannot read the initializer file {path}: {error}") from None
        try:
            if int(stored["format_version"]) != FORMAT_VERSION or str(stored["kind"]) != cls.name:
                raise ValueError(f"{path} holds a {stored['kind']} initializer of format "
                                 f"{stored['format_version']}, not a {cls.name} of format "
                                 f"{FORMAT_VERSION}")
            trained_for = GspGeometry(**json.loads(str(stored["geometry_json"])))
            workspace = Workspace.from_arrays(stored["workspace"])
            scaling = _Standardised(*(stored[k] for k in ("x_mean", "x_scale", "y_mean",
                                                           "y_scale")))
            arrays = {k: stored[k] for k in cls.array_names}
            info = json.loads(str(stored["info_json"]))
        except KeyError as missing:
            raise ValueError(f"the initializer file {path} is malformed: no {missing}") from None
        initializer = cls(trained_for, workspace, scaling, arrays, info)
        if geometry is not None:
            initializer.check_geometry(geometry)
        return initializer

    def _inputs(self, r: ArrayLike) -> np.ndarray:
        return (np.asarray(r, dtype=float) - self.scaling.x_mean) / self.scaling.x_scale

    def _outputs(self, y: np.ndarray) -> np.ndarray:
        return y * self.scaling.y_scale + self.scaling.y_mean


class SvrInitializer(_LearnedInitializer):
    """The paper's SVR guess, evaluated fused: one RBF kernel row against the union of the
    eight models' support vectors, times an (n_sv, 8) dual-coefficient matrix."""

    name = "svr"
    array_names = ("support_vectors", "dual_coef", "intercept", "gamma")

    def __init__(self, geometry: GspGeometry, workspace: Workspace, scaling: _Standardised,
                 arrays: Mapping[str, ArrayLike], info: Mapping[str, Any]) -> None:
        super().__init__(geometry, workspace, scaling, arrays, info)
        gamma = float(self.arrays["gamma"])
        sv = self.arrays["support_vectors"]
        # exp(-γ|x - s|²) = exp(x·(2γ s) - γ|s|²) · exp(-γ|x|²): one matrix product and one
        # in-place exp per call; the output scaling is folded into the coefficients.
        self._gamma = gamma
        self._sv_gain = np.ascontiguousarray(2.0 * gamma * sv.T)
        self._sv_offset = -gamma * np.einsum("ij,ij->i", sv, sv)
        self._coef = self.arrays["dual_coef"] * scaling.y_scale
        self._offset = self.arrays["intercept"] * scaling.y_scale + scaling.y_mean
        self._x_gain = 1.0 / scaling.x_scale
        self._x_shift = -scaling.x_mean / scaling.x_scale

    def guess(self, r: ArrayLike) -> np.ndarray:
        x = np.asarray(r, dtype=float) * self._x_gain + self._x_shift
        k = x @ self._sv_gain
        k += self._sv_offset
        np.exp(k, out=k)
        if x.ndim == 1:
            return (k @ self._coef) * np.exp(-self._gamma * (x @ x)) + self._offset
        y = k @ self._coef
        y *= np.exp(-self._gamma * np.einsum("ij,ij->i", x, x))[:, None]
        y += self._offset
        return y

    @classmethod
    def train(cls, geometry: GspGeometry, workspace: Workspace | None = None,
              parameters: SvrParameters | None = None, seed: int = 0) -> "SvrInitializer":
        """Trains the eight SVRs on ``parameters.samples`` IK poses of the workspace."""
        from sklearn.svm import SVR

        workspace = workspace or Workspace()
        parameters = parameters or SvrParameters()
        start = time.perf_counter()
        X, Y = training_data(geometry, workspace, parameters.samples, seed)
        scaling = _Standardised.fit(X, Y)
        Xs = (X - scaling.x_mean) / scaling.x_scale
        Ys = (Y - scaling.y_mean) / scaling.y_scale
        models = [SVR(kernel="rbf", gamma=parameters.gamma, C=parameters.C,
                      epsilon=parameters.epsilon, cache_size=500).fit(Xs, Ys[:, k])
                  for k in tqdm(range(8), desc="training the FK guess (SVR)", unit="model",
                                file=sys.stderr, disable=None)]
        union = np.unique(np.concatenate([m.support_ for m in models]))
        position = {index: row for row, index in enumerate(union)}
        dual = np.zeros((union.size, 8))
        for k, m in enumerate(models):
            dual[[position[i] for i in m.support_], k] = m.dual_coef_[0]
        arrays = dict(support_vectors=Xs[union], dual_coef=dual,
                      intercept=np.array([m.intercept_[0] for m in models]),
                      gamma=np.array(parameters.gamma))
        info = dict(parameters=dataclasses.asdict(parameters), seed=seed,
                    training_seconds=time.perf_counter() - start,
                    support_vectors=int(union.size))
        return cls(geometry, workspace, scaling, arrays, info)


class MlpInitializer(_LearnedInitializer):
    """The paper's network: two tanh hidden layers (15, 10), linear output (scikit-learn's
    MLPRegressor), evaluated from its weight arrays."""

    name = "mlp"
    array_names = ("W0", "b0", "W1", "b1", "W2", "b2")

    def guess(self, r: ArrayLike) -> np.ndarray:
        a = self.arrays
        h = np.tanh(self._inputs(r) @ a["W0"] + a["b0"])
        h = np.tanh(h @ a["W1"] + a["b1"])
        return self._outputs(h @ a["W2"] + a["b2"])

    @classmethod
    def train(cls, geometry: GspGeometry, workspace: Workspace | None = None,
              parameters: MlpParameters | None = None, seed: int = 0) -> "MlpInitializer":
        """Trains the network (L-BFGS) on ``parameters.samples`` IK poses of the workspace."""
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.neural_network import MLPRegressor

        workspace = workspace or Workspace()
        parameters = parameters or MlpParameters()
        start = time.perf_counter()
        X, Y = training_data(geometry, workspace, parameters.samples, seed)
        scaling = _Standardised.fit(X, Y)
        net = MLPRegressor(hidden_layer_sizes=tuple(parameters.hidden_layers),
                           activation="tanh", solver="lbfgs", max_iter=parameters.max_iter,
                           alpha=parameters.alpha, tol=1e-10, random_state=seed)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            net.fit((X - scaling.x_mean) / scaling.x_scale,
                    (Y - scaling.y_mean) / scaling.y_scale)
        stopped_early = any(issubclass(w.category, ConvergenceWarning) for w in caught)
        if len(net.coefs_) != 3:
            raise ValueError("MlpInitializer stores exactly two hidden layers")
        arrays = {f"W{i}": w for i, w in enumerate(net.coefs_)}
        arrays.update({f"b{i}": b for i, b in enumerate(net.intercepts_)})
        info = dict(parameters=dataclasses.asdict(parameters), seed=seed,
                    training_seconds=time.perf_counter() - start, iterations=int(net.n_iter_),
                    reached_max_iter=stopped_early)
        return cls(geometry, workspace, scaling, arrays, info)


def training_data(geometry: GspGeometry, workspace: Workspace, samples: int, seed: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """IK data over the workspace: X = leg lengths (n, 6), Y = dual quaternions (n, 8)."""
    position, quaternion = sample_poses(geometry, workspace, samples, np.random.default_rng(seed))
    return inverse_kinematics(geometry, position, quaternion), dual_quaternion(position,
                                                                                quaternion)


_KINDS: dict[str, type[SvrInitializer] | type[MlpInitializer]] = {
    "svr": SvrInitializer, "mlp": MlpInitializer}


def initializer_path(kind: str, geometry: GspGeometry, directory: str | Path | None = None
                     ) -> Path:
    """The cache file of the ``kind`` initializer for ``geometry``."""
    directory = Path(directory) if directory else cache_dir()
    return directory / f"{kind}-{geometry.fingerprint()}.npz"


def shipped_path(kind: str) -> Path:
    """The initializer shipped in the package (models/initializers/) for the default
    platform."""
    return model_file(f"initializers/default_{kind}.npz")


def load_or_train(kind: str, geometry: GspGeometry, workspace: Workspace | None = None,
                  log: Callable[[str], object] | None = None) -> Initializer:
    """The ``kind`` initializer for ``geometry``: the one shipped in models/initializers if it
    was trained for this geometry (and workspace), else the cached one, else trained now and
    cached (see ``cache_dir``)."""
    if kind == "home":
        return HomeInitializer(geometry)
    if kind not in _KINDS:
        raise ValueError(f"unknown initializer {kind!r}: choose one of 'svr', 'mlp', 'home'")
    cls = _KINDS[kind]
    workspace = workspace or Workspace()
    for path in (shipped_path(kind), initializer_path(kind, geometry)):
        if path.exists():
            loaded = cls.load(path)
            if loaded.geometry == geometry and loaded.workspace == workspace:
                return loaded
    cached = initializer_path(kind, geometry)
    if log:
        log(f"training the FK guess ({kind}) for this geometry ({geometry.fingerprint()}), "
            f"~{TRAINING_SECONDS[kind]:.0f} s, cached after in {cached} ...")
    trained = cls.train(geometry, workspace)
    trained.save(cached)
    if log:
        log(f"trained the FK guess ({kind}) in {trained.info['training_seconds']:.0f} s")
    return trained


def stderr_line(line: str) -> None:
    """A ``log`` for ``load_or_train`` that says its line on stderr (``gsp-drake: LINE``):
    what the closed loop's estimator gives it, so a new geometry's training is never
    silent."""
    print(f"gsp-drake: {line}", file=sys.stderr, flush=True)
