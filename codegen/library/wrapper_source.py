"""guidedog's compiled model library (written by `make codegen`; see README, "Import API").

    import generated
    dog = generated.load("vision60")          # also "human"
    dog.coordinates                            # ['x', 'y', 'z', 'yaw', 'pitch', 'roll', joints...]
    dog.frames                                 # named frames
    dog.mass_matrix(q); dog.bias_forces(q, dq)
    dog.frame_position("head", q); dog.frame_jacobian("head", q)   # world frame, 3 x n
    dog.dynamics("FL_FR_HL_HR", q, dq, u, F)   # -> (ddq, lambda)
    dog.impact("FL_FR_HR", q, dq)              # -> (dq_plus, impulse)

Every call goes through ctypes on pre-allocated buffers (no casadi at run time).  For the hot
path take a private `CompiledFunction` with `model.function(name, private=True)`, write into
its `inputs` arrays, call `eval()` and read its `outputs` arrays (no copies, no checks).
Matrices are column-major (Fortran order), as casadi stores them.
"""
from __future__ import annotations

import ctypes
import hashlib
import json
import warnings
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

HERE = Path(__file__).resolve().parent
__all__ = ["load", "load_library", "available", "manifest", "Library", "Model", "CompiledFunction", "GeneratedLibraryMissing", "UnknownName"]


class GeneratedLibraryMissing(RuntimeError):
    """The compiled library (or the manifest) is not there: run `make codegen`."""


class UnknownName(KeyError):
    """An unknown model, frame, contact set or function name; the message lists the valid ones."""

    def __str__(self) -> str:
        return str(self.args[0])


def manifest() -> dict:
    path = HERE / "manifest.json"
    if not path.exists():
        raise GeneratedLibraryMissing(
            f"{path} not found: the compiled models have not been generated yet; run `make codegen`"
        )
    return json.loads(path.read_text())


def available() -> list[str]:
    """Names of the generated models."""
    try:
        return sorted(manifest()["models"])
    except GeneratedLibraryMissing:
        return []


_LIBS: dict[str, ctypes.CDLL] = {}
_VOIDP = ctypes.c_void_p
_INT = ctypes.c_longlong


def _ptr_array(arrays: Sequence[np.ndarray | None], size: int):
    arr = (_VOIDP * max(size, 1))()
    for i, a in enumerate(arrays):
        arr[i] = a.ctypes.data if a is not None and a.size else None
    return arr


def _user_shape(entry: Sequence) -> tuple[int, ...]:
    """Array shape of a manifest input / output [name, [rows, cols], kind]: vectors are 1-D,
    matrices stay 2-D even with one column (one frame, one coordinate); older manifests
    without a kind squeeze every column."""
    r, c = entry[1]
    kind = entry[2] if len(entry) > 2 else ("vector" if c == 1 else "matrix")
    return (r,) if kind == "vector" and c == 1 else (r, c)


class CompiledFunction:
    """One generated function with its own input / output buffers."""

    def __init__(self, lib: ctypes.CDLL, name: str, info: dict) -> None:
        self.name = name
        self.doc = info.get("doc", "")
        self.input_names = [e[0] for e in info["inputs"]]
        self.output_names = [e[0] for e in info["outputs"]]
        self.input_shapes = [_user_shape(e) for e in info["inputs"]]
        self.output_shapes = [_user_shape(e) for e in info["outputs"]]
        try:
            fn = lib[name]  # a function object of our own: no argtypes, the arguments are ctypes objects
            work = getattr(lib, name + "_work")
        except AttributeError:
            raise GeneratedLibraryMissing(
                f"function '{name}' is in the manifest but not in the library: run `make codegen`"
            ) from None
        fn.restype = ctypes.c_int
        sz = [_INT() for _ in range(4)]
        work.argtypes = [ctypes.POINTER(_INT)] * 4
        work(*[ctypes.byref(s) for s in sz])
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sz)
        self.inputs = [np.zeros(s, order="F") for s in self.input_shapes]
        self.outputs = [np.zeros(s, order="F") for s in self.output_shapes]
        self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(n_w, 1))
        self._arg = _ptr_array(self.inputs, n_arg)
        self._res = _ptr_array(self.outputs, n_res)
        self._call = fn
        self.library = lib  # the shared library it is from (which model: Library._lib)
        # prebuilt ctypes arguments: a call converts nothing (0.34 us per call here against 0.46 us with argtypes)
        self._argv = (_VOIDP(ctypes.addressof(self._arg)), _VOIDP(ctypes.addressof(self._res)),
                      _VOIDP(self._iw.ctypes.data), _VOIDP(self._w.ctypes.data), ctypes.c_int(0))
        self._single = len(self.outputs) == 1
        self._n_in = len(self.inputs)

    def eval(self) -> None:
        """Run on the current `inputs` buffers, writing the `outputs` buffers (hot path)."""
        if self._call(*self._argv):
            raise RuntimeError(f"generated function {self.name} returned an error")

    def bind_input(self, k: int, array: np.ndarray) -> None:
        """Make input k read `array` in place from now on (no copy per call): e.g. another
        function's output buffer, or the parameter buffer of another function.  The array must be
        float64, contiguous in Fortran order and of the input's size; it is kept alive."""
        a = array
        if not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.size != self.inputs[k].size \
                or not a.flags.f_contiguous:
            raise ValueError(f"{self.name}: bind_input('{self.input_names[k]}') needs a Fortran-contiguous float64 "
                             f"array of {self.inputs[k].size} entries, got {getattr(a, 'shape', type(a).__name__)}")
        self.inputs[k] = a
        self._arg[k] = a.ctypes.data if a.size else None

    def bind_output(self, k: int, array: np.ndarray) -> None:
        """Make output k write into `array` from now on (same conditions as `bind_input`)."""
        a = array
        if not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.size != self.outputs[k].size \
                or not a.flags.f_contiguous or not a.flags.writeable:
            raise ValueError(f"{self.name}: bind_output('{self.output_names[k]}') needs a writeable Fortran-contiguous "
                             f"float64 array of {self.outputs[k].size} entries, got {getattr(a, 'shape', type(a).__name__)}")
        self.outputs[k] = a
        self._res[k] = a.ctypes.data if a.size else None

    def _fill_slow(self, args) -> None:
        for k, value in enumerate(args):
            try:
                a = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise TypeError(f"{self.name}: input '{self.input_names[k]}' must be an array of numbers, "
                                f"got {type(value).__name__}") from None
            want = self.input_shapes[k]
            if a.shape != want:
                flat_ok = (len(want) == 1 and a.size == want[0] and (a.ndim == 1 or max(a.shape) == a.size)) or (
                    len(want) == 2 and want[1] == 1 and a.shape == (want[0],))  # a one-column matrix given flat
                if not flat_ok:
                    raise ValueError(
                        f"{self.name}: input '{self.input_names[k]}' must have shape {want}, got {a.shape}"
                    )
                a = a.reshape(want)
            self.inputs[k][...] = a

    def __call__(self, *args):
        """Copy the arguments in, evaluate, return copies of the outputs (one array or a tuple)."""
        if len(args) != self._n_in:
            raise TypeError(f"{self.name}({', '.join(self.input_names)}) takes {self._n_in} "
                            f"arguments, got {len(args)}")
        try:
            for buf, a, shape in zip(self.inputs, args, self.input_shapes):
                if a.shape != shape:
                    raise ValueError
                buf[...] = a
        except (AttributeError, ValueError, TypeError):
            self._fill_slow(args)
        if self._call(*self._argv):
            raise RuntimeError(f"generated function {self.name} returned an error")
        if self._single:
            return self.outputs[0].copy()
        return tuple([o.copy() for o in self.outputs])

    def __repr__(self) -> str:
        ins = ", ".join(f"{n}{list(s)}" for n, s in zip(self.input_names, self.input_shapes))
        outs = ", ".join(f"{n}{list(s)}" for n, s in zip(self.output_names, self.output_shapes))
        return f"<{self.name}({ins}) -> ({outs})>"


def _finite(values: Iterable) -> np.ndarray:
    return np.array([np.inf if v is None else v for v in values], dtype=float)


class Library:
    """A generated library of compiled functions (a model, or a model-independent one such as `leash`)."""

    kind = "library"

    def __init__(self, name: str, info: dict, lib: ctypes.CDLL) -> None:
        self.name = name
        self.info = info
        self._lib = lib
        self.functions: list[str] = list(info["functions"])
        self._cache: dict[str, CompiledFunction] = {}

    def function(self, name: str, private: bool = False) -> CompiledFunction:
        """The compiled function `name`; `private=True` gives fresh buffers of your own."""
        if name not in self.info["functions"]:
            raise UnknownName(f"{self.kind} '{self.name}' has no function '{name}'; functions: {self.functions}")
        if private:
            return CompiledFunction(self._lib, name, self.info["functions"][name])
        fn = self._cache.get(name)
        if fn is None:
            fn = self._cache[name] = CompiledFunction(self._lib, name, self.info["functions"][name])
        return fn

    def __repr__(self) -> str:
        return f"<generated {self.kind} '{self.name}': {len(self.functions)} functions>"


class Model(Library):
    """A generated model: its facts from the manifest and its compiled functions."""

    kind = "model"

    def __init__(self, name: str, info: dict, lib: ctypes.CDLL) -> None:
        super().__init__(name, info, lib)
        self.coordinates: list[str] = list(info["coordinates"])
        self.floating_base: bool = bool(info.get("floating_base", True))
        self.mimic: dict = dict(info.get("mimic") or {})
        self.n: int = info["n"]
        self.m: int = info["m"]
        self.actuated: list[str] = list(info["actuated"])
        self.mass: float = info["mass"]
        self.frames: list[str] = list(info["frames"])
        self.feet: dict[str, str] = dict(info["feet"])
        self.contact_sets: dict[str, list[str]] = dict(info["contact_sets"])
        self.leash: dict | None = info.get("leash")
        self.gait: dict | None = info.get("gait")
        lim = info["limits"]
        self.lower = np.array([-np.inf if v is None else v for v in lim["lower"]], dtype=float)
        self.upper = _finite(lim["upper"])
        self.effort = _finite(lim["effort"])
        self.velocity_limit = _finite(lim["velocity"])
        self._fidx = {f: i for i, f in enumerate(self.frames)}
        self._dt = None

    # -------------------------------------------------------------- lookup
    def frame_index(self, frame: str) -> int:
        try:
            return self._fidx[frame]
        except KeyError:
            raise UnknownName(f"model '{self.name}' has no frame '{frame}'; frames: {self.frames}") from None

    def contact_set(self, feet: str | Iterable[str]) -> str:
        """Canonical contact-set name from a name ('FL_HR', 'flight') or an iterable of feet."""
        if isinstance(feet, str):
            if feet in self.contact_sets:
                return feet
            raise UnknownName(
                f"model '{self.name}' has no contact set '{feet}'; contact sets: {list(self.contact_sets)}"
            )
        order = list(self.feet)
        feet = list(feet)
        for f in feet:
            if f not in order:
                raise UnknownName(f"model '{self.name}' has no foot '{f}'; feet: {order}")
        name = "_".join(sorted(feet, key=order.index)) or "flight"
        return self.contact_set(name)

    def coordinate_index(self, name: str) -> int:
        try:
            return self.coordinates.index(name)
        except ValueError:
            raise UnknownName(f"model '{self.name}' has no coordinate '{name}'; coordinates: {self.coordinates}") \
                from None

    # -------------------------------------------------------------- dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """D(q), n x n."""
        return self.function("mass_matrix")(q)

    def bias_forces(self, q, dq) -> np.ndarray:
        """H = C(q, dq) dq + G(q)."""
        return self.function("bias_forces")(q, dq)

    def mass_matrix_and_bias(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """(D(q), H(q, dq)) in one generated call (`dynamics_terms`: the kinematics they share is
        computed once); the same values as mass_matrix(q) and bias_forces(q, dq)."""
        dt = self._dt
        if dt is None:
            f = self.function("dynamics_terms", private=True)
            dt = self._dt = (f, f.inputs[0], f.inputs[1], f.outputs[0], f.outputs[1], f._call, f._argv, (self.n,))
        f, i0, i1, o0, o1, call, argv, shape = dt
        if getattr(q, "shape", None) != shape or getattr(dq, "shape", None) != shape:
            return f(q, dq)  # the checked path: converts, or says which argument is wrong
        i0[...] = q
        i1[...] = dq
        if call(*argv):
            raise RuntimeError("generated function dynamics_terms returned an error")
        return o0.copy(), o1.copy()

    def gravity_forces(self, q) -> np.ndarray:
        return self.function("gravity_forces")(q)

    def input_matrix(self) -> np.ndarray:
        """B = [0; I], n x m."""
        return self.function("input_matrix")()

    def energy(self, q, dq) -> tuple[float, float]:
        """(kinetic, potential) energy."""
        T, V = self.function("energy")(q, dq)
        return float(T[0]), float(V[0])

    def momentum(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """(linear momentum, angular momentum about the world origin), world frame."""
        return self.function("momentum")(q, dq)

    def dynamics(self, contact_set, q, dq, u, F=None) -> tuple[np.ndarray, np.ndarray]:
        """Constrained forward dynamics (ddq, lambda) with the given feet on the ground.

        `F` is the leash force of eq. coupled_dyn (the force on the human's hand; the model's
        spec says with which sign it acts on this agent); None means zero.
        """
        fn = self.function("dynamics_" + self.contact_set(contact_set))
        return fn(q, dq, u, np.zeros(3) if F is None else F)

    def impact(self, contact_set, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """Rigid impact into `contact_set` (the contacts after the impact): (dq_plus, impulse)."""
        name = self.contact_set(contact_set)
        if name == "flight":
            raise UnknownName("an impact needs at least one foot in the post-impact contact set")
        return self.function("impact_" + name)(q, dq)

    # -------------------------------------------------------------- kinematics
    def frame_positions(self, q) -> np.ndarray:
        """3 x nf world positions of all named frames (column k = frames[k])."""
        return self.function("frame_positions")(q)

    def frame_position(self, frame: str, q) -> np.ndarray:
        k = self.frame_index(frame)
        return self.function("frame_positions")(q)[:, k]

    def frame_rotation(self, frame: str, q) -> np.ndarray:
        k = self.frame_index(frame)
        return self.function("frame_rotations")(q)[:, 3 * k:3 * k + 3]

    def frame_jacobian(self, frame: str, q) -> np.ndarray:
        """3 x n world-frame translational Jacobian of the frame's point."""
        k = self.frame_index(frame)
        return self.function("frame_jacobians")(q)[3 * k:3 * k + 3, :]

    def frame_dJdq(self, frame: str, q, dq) -> np.ndarray:
        """dJ/dt dq of the frame's point (its acceleration at zero ddq)."""
        k = self.frame_index(frame)
        return self.function("frame_dJdq")(q, dq)[:, k]

    def center_of_mass(self, q) -> np.ndarray:
        return self.function("center_of_mass")(q)[0]

    def com_jacobian(self, q) -> np.ndarray:
        return self.function("center_of_mass")(q)[1]

    def __repr__(self) -> str:
        return f"<generated model '{self.name}': n={self.n}, m={self.m}, {len(self.functions)} functions>"


def _open(info: dict) -> ctypes.CDLL:
    path = HERE / info["library"]
    if not path.exists():
        raise GeneratedLibraryMissing(f"{path} not found: run `make codegen`")
    lib = _LIBS.get(str(path))
    if lib is None:
        lib = _LIBS[str(path)] = ctypes.CDLL(str(path))
    return lib


def load(name: str) -> Model:
    """Load generated model `name` ("vision60", "human", or any model built with `python -m codegen`)."""
    models = manifest()["models"]
    if name not in models:
        raise UnknownName(
            f"no generated model '{name}'; generated models: {sorted(models)} "
            f"(run `make codegen`, or `python -m codegen <file.urdf> --name {name}`)"
        )
    info = models[name]
    lib = _open(info)
    urdf = HERE.parent / info["urdf"]
    if urdf.exists() and hashlib.sha256(urdf.read_bytes()).hexdigest() != info["urdf_sha256"]:
        warnings.warn(
            f"generated model '{name}' was built from an older {info['urdf']}; run `make codegen`", stacklevel=2
        )
    return Model(name, info, lib)


def load_library(name: str) -> Library:
    """Load a model-independent generated library (`leash`: leash coordinates and baseline force)."""
    libs = manifest().get("libraries", {})
    if name not in libs:
        raise GeneratedLibraryMissing(f"no generated library '{name}' (generated: {sorted(libs)}): run `make codegen`")
    return Library(name, libs[name], _open(libs[name]))
