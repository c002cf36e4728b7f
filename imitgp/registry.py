"""The registry of primitives: one decorated function per primitive.

The bottom layer with :mod:`imitgp.kinds` (DESIGN.md "Layout"): every layer names
primitives through here, and this module imports nothing of imitgp but the kinds.
The built-in primitives register themselves when :mod:`imitgp.vision` is imported
(:mod:`imitgp.program` does that for every user of programs); :func:`primitives`
hands out a read-only view of the table.

``@primitive`` reads a function's signature: positional arguments annotated with
:data:`Image`, :data:`Flow`, :data:`Real` or :data:`Bool` are its typed inputs;
keyword-only arguments annotated ``Annotated[type, <Param>]`` are its parameters
with their Table 1 distribution and range; a keyword-only ``ctx`` receives the
:class:`FrameContext`. Grammars, generation, JSON, the viewer and both
interpreters discover primitives here; adding one means adding one function.

Modes say how a primitive sees time (the interpreters honour them identically):

``map``
    ``fn(*inputs, **params)``: a pure function of the current inputs. For REAL and
    BOOL inputs it must work elementwise on arrays (the batched interpreter passes
    whole ``(T,)`` series at once).
``pair``
    ``fn(previous, current, **params)``: of the previous frame's input and the
    current one (one input); on the first frame ``previous`` is the current input.
``recurrent``
    ``fn(state, *inputs, **params) -> (state, output)``; ``state`` is None at first.
``terminal``
    ``fn(**params, ctx)``: no inputs; reads the frame context. Works on a per-frame
    context and on a whole-clip one (arrays over time) alike.
"""

from __future__ import annotations

import inspect
import typing
from collections.abc import Callable, Mapping
import dataclasses
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Annotated, Any, Literal

import numpy as np

from imitgp.kinds import Kind, Param

__all__ = [
    "Bool",
    "Command",
    "Flow",
    "FrameContext",
    "Image",
    "Linear",
    "Primitive",
    "Real",
    "get",
    "known",
    "primitive",
    "primitives",
]

Image = Annotated[np.ndarray, Kind.IMAGE]
Flow = Annotated[np.ndarray, Kind.FLOW]
Real = Annotated[Any, Kind.REAL]
Bool = Annotated[Any, Kind.BOOL]
Command = Annotated[Any, Kind.COMMAND]

Mode = Literal["map", "pair", "recurrent", "terminal"]


@dataclass(frozen=True)
class FrameContext:
    """What a program sees besides its trees' values, for one frame or a whole clip.

    Attributes
    ----------
    image : float32[H, W] (or [T, H, W] / list of frames for a clip)
        The camera image (``videoImage``), gray levels.
    dt : float (or float64[T])
        Seconds since the previous frame.
    rotation : float (or float64[T])
        Robot heading change since the previous frame, rad, left positive; used to
        de-rotate optical flow.
    target_distance : float (or float64[T])
        Distance to the target, cm (0 when unknown).
    target_direction : float (or float64[T])
        Direction of the target, degrees, left positive (0 when unknown).
    camera_k : float64[3, 3]
        Intrinsics of ``image``; flow primitives rescale it to their input's size.
    filtered : IMAGE or None
        The detection tree's filtered image (``previouslyFilteredImage``), in the
        restricted structure only.
    """

    image: Any
    dt: Any
    rotation: Any
    target_distance: Any
    target_direction: Any
    camera_k: np.ndarray
    filtered: Any = None
    size: tuple[int, int] = (0, 0)  # (width, height) of ``image``

    def at(self, t: int, filtered: Any = None) -> FrameContext:
        """The per-frame context of frame ``t`` of a clip context."""
        return FrameContext(self.image[t], float(self.dt[t]), float(self.rotation[t]),
                            float(self.target_distance[t]), float(self.target_direction[t]),
                            self.camera_k, filtered, self.size)


@dataclass(frozen=True)
class Linear:
    """A primitive whose output is linear in some of its parameters, per frame:
    ``intercept + sum_i coefficient_i * feature_i``.

    Fitness fits those parameters by least squares (``imitgp.evaluate.fitting``) and the
    batched interpreter caches the features, which do not depend on the coefficients.
    The primitive's own function must compute :meth:`combine` of :attr:`features`, so
    that both interpreters give the same numbers.

    Attributes
    ----------
    features : callable
        ``features(*inputs, **params) -> float64[n]`` for one frame.
    feature_key : callable
        ``feature_key(params) -> str``: what the features depend on (not the coefficients).
    coefficients : callable
        ``coefficients(params) -> (intercept, float64[n])``.
    with_coefficients : callable
        ``with_coefficients(params, intercept, coefficients) -> params`` (the intercept
        clipped to the parameter's range).
    table : callable, optional
        ``table(frames) -> array``: a clip's input prepared once (the window integral's
        integral images), shared by every node of this primitive reading the same input.
    table_features : callable, optional
        ``table_features(table, **params) -> float64[T, n]``: the clip's features from
        :attr:`table`, equal to :attr:`features` frame by frame to the last bit.
    """

    features: Callable
    feature_key: Callable
    coefficients: Callable
    with_coefficients: Callable
    table: Callable | None = None
    table_features: Callable | None = None

    @staticmethod
    def combine(intercept: Any, coefficients: Any, features: np.ndarray) -> Any:
        """``intercept + sum_i c_i f_i``, for one frame's ``float64[n]`` or a clip's ``[T, n]``.

        The same order of operations for both shapes, so per-frame and per-clip values
        are equal to the last bit.
        """
        features = np.asarray(features, np.float64)
        total = np.full(features.shape[:-1], intercept, np.float64) if features.ndim > 1 else \
            np.float64(intercept)
        for i, c in enumerate(coefficients):
            total = total + np.float64(c) * features[..., i]
        return total


@dataclass(frozen=True, eq=False)
class Primitive:
    """A registered primitive: its signature, parameters and implementation."""

    name: str
    returns: Kind
    inputs: tuple[Kind, ...]
    params: Mapping[str, Param]
    symbol: str
    mode: Mode
    fn: Callable
    doc: str
    wants_ctx: bool = False
    extension: bool = False  # beyond the paper: only in grammars that opt in
    per_frame: bool = field(default=False)
    linear: Linear | None = None  # linear in some parameters (least-squares fitting)
    reads: frozenset[str] = frozenset()  # the FrameContext fields a terminal reads (e.g. "filtered")
    integrates_windows: bool = False  # a window integral: its input is what a detection tree filters

    @property
    def reads_filtered(self) -> bool:
        """Whether it reads the detection tree's filtered image (the restricted structure only)."""
        return "filtered" in self.reads

    @property
    def summary(self) -> str:
        """First line of the docstring."""
        return self.doc.strip().splitlines()[0] if self.doc.strip() else self.name

    def check_params(self, params: Mapping[str, Any]) -> str | None:
        """None when ``params`` are complete and in range, else the first problem."""
        unknown = set(params) - set(self.params)
        if unknown:
            return f"unknown parameter {sorted(unknown)[0]!r} (known: {', '.join(self.params) or 'none'})"
        for name, spec in self.params.items():
            if name not in params:
                return f"parameter {name} is missing"
            problem = spec.check(params[name])
            if problem:
                return f"parameter {name} {problem}"
        return None

    def sample_params(self, rng: np.random.Generator) -> dict[str, Any]:
        return {name: spec.sample(rng) for name, spec in self.params.items()}


_REGISTRY: dict[str, Primitive] = {}
_CONTEXT_FIELDS = frozenset(f.name for f in dataclasses.fields(FrameContext)) - {"size"}


def _kind_of(annotation: Any) -> Kind | None:
    if typing.get_origin(annotation) is Annotated:
        for extra in typing.get_args(annotation)[1:]:
            if isinstance(extra, Kind):
                return extra
    return None


def _param_of(annotation: Any) -> Param | None:
    if typing.get_origin(annotation) is Annotated:
        for extra in typing.get_args(annotation)[1:]:
            if isinstance(extra, Param):
                return extra
    return None


def primitive(*, returns: Kind, symbol: str | None = None, mode: Mode = "map", name: str | None = None,
              extension: bool = False, linear: Linear | None = None, reads: tuple[str, ...] = (),
              integrates_windows: bool = False) -> Callable[[Callable], Callable]:
    """Register a function as a primitive (see the module docstring for the rules).

    Parameters
    ----------
    returns : Kind
        The type of the output.
    symbol : str, optional
        The grammar's class of the primitive (e.g. ``SPATIAL_FILTER``); defaults to
        the return type's name.
    mode : {'map', 'pair', 'recurrent', 'terminal'}
        How the primitive sees time.
    name : str, optional
        The name in programs and grammars (default: the function's name).
    extension : bool
        True for primitives beyond the paper (grammars opt in).
    linear : Linear, optional
        How the output is linear in some parameters (``map`` primitives of one input).
    reads : tuple of str
        The :class:`FrameContext` fields a terminal reads (``"image"``, ``"filtered"``,
        ``"target_distance"``...): what structures, generation and viewers ask of it.
    integrates_windows : bool
        A window integral (formula 1): a detection tree's first one says which image
        the tree filtered (``previouslyFilteredImage`` of the restricted structure).
    """
    unknown = set(reads) - _CONTEXT_FIELDS
    if unknown:
        raise ValueError(f"reads: unknown context field {sorted(unknown)[0]!r} (fields: {', '.join(sorted(_CONTEXT_FIELDS))})")

    def register(fn: Callable) -> Callable:
        hints = typing.get_type_hints(fn, include_extras=True)
        signature = inspect.signature(fn)
        inputs: list[Kind] = []
        params: dict[str, Param] = {}
        wants_ctx = False
        positional = [p for p in signature.parameters.values()
                      if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        skip = {"pair": 1, "recurrent": 1}.get(mode, 0)  # previous input / state
        for p in positional[skip:]:
            kind = _kind_of(hints.get(p.name))
            if kind is None:
                raise TypeError(f"{fn.__name__}: input {p.name} needs an Image/Flow/Real/Bool annotation")
            inputs.append(kind)
        for p in signature.parameters.values():
            if p.kind is not p.KEYWORD_ONLY:
                continue
            if p.name == "ctx":
                wants_ctx = True
                continue
            spec = _param_of(hints.get(p.name))
            if spec is None:
                raise TypeError(f"{fn.__name__}: parameter {p.name} needs Annotated[type, Param]")
            params[p.name] = spec
        if mode == "pair" and len(inputs) != 1:
            raise TypeError(f"{fn.__name__}: a pair primitive takes (previous, current)")
        primitive_name = name or fn.__name__
        if primitive_name in _REGISTRY:
            raise ValueError(f"primitive {primitive_name!r} is registered twice")
        if linear is not None and (mode != "map" or len(inputs) != 1 or returns is not Kind.REAL):
            raise TypeError(f"{fn.__name__}: a linear primitive is a map of one input to REAL")
        per_frame = any(k in (Kind.IMAGE, Kind.FLOW) for k in inputs) or returns in (Kind.IMAGE, Kind.FLOW)
        _REGISTRY[primitive_name] = Primitive(
            name=primitive_name, returns=returns, inputs=tuple(inputs),
            params=MappingProxyType(params), symbol=symbol or returns.value, mode=mode, fn=fn,
            doc=inspect.getdoc(fn) or "", wants_ctx=wants_ctx, extension=extension,
            per_frame=per_frame and mode != "terminal", linear=linear, reads=frozenset(reads),
            integrates_windows=integrates_windows,
        )
        return fn

    return register


def get(name: str) -> Primitive:
    """The primitive called ``name``; KeyError naming it otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown primitive {name!r}") from None


def known(name: str) -> bool:
    """Whether a primitive called ``name`` is registered."""
    return name in _REGISTRY


def primitives() -> Mapping[str, Primitive]:
    """Every registered primitive by name: a read-only view (import :mod:`imitgp.vision` for
    the built-in ones)."""
    return MappingProxyType(_REGISTRY)
