"""The polynomial structure of a drift kernel, read off the kernel itself (no retyped equations).

The drift c(Y, t) of the cable-car model (Eqs. 3.5-3.6, :func:`building_sway.model.drift_into`)
is a polynomial of degree <= 3 in the state Y whose coefficients are polynomials (products of
at most two entries; three in the car frame of :mod:`building_sway.moments.car_frame`) in the packed
coefficient vector ``coef`` (:func:`model.coefficient_offsets`; e.g. beta_r^(2) (2 zeta_f
Omega0) multiplies v0' through v0'' = X - 2 zeta_f Omega0 v0' - Omega0^2 v0). Moment
equations need that structure as a sparse table: for every drift component i and monomial
Y^gamma, the coefficient a_{i,gamma}(coef).

How it is extracted
-------------------
The kernels of :mod:`building_sway.model` are plain Python with ``a[..., k]`` indexing and
``+ - *`` only, so they run unchanged on numpy *object* arrays.
:meth:`PolynomialDrift.from_kernel` calls the kernel once with every state entry a symbol y_k
and every coefficient a symbol c_l (:class:`_Poly`, exact polynomial arithmetic with float
numeric factors). The result is the exact expansion

    c_i(Y; coef) = sum_gamma a_{i,gamma}(coef) Y^gamma,
    a_{i,gamma}(coef) = sum_terms f_term prod_l coef_l         (f_term the numeric factor)

with no interpolation, sampling or finite differences: the factors are the kernel's own
floating-point constants, combined in the kernel's order of operations. A kernel that is not
polynomial in (Y, coef) (a division by a state, ``sqrt`` of a coefficient, a branch on a value)
raises :class:`~building_sway.errors.ParameterError` naming the kernel. ``tests/test_closure.py``
checks the table against ``model.drift_into`` at random points (exact to rounding).

At run time :func:`monomial_values_into` (numba ``register_jitable``) evaluates all
a_{i,gamma}(coef) from one packed coefficient vector in a few hundred flops.

Monomials are sorted tuples of state indices (multisets): (0, 0, 4) is Y_0^2 Y_4.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import ParameterError

from ..jit import jitable

__all__ = ["PolynomialDrift", "monomial_values_into", "monomial_power"]

_MAX_COEF_FACTORS = 3  # width of the coefficient-product table (a term is prod of <= 3 coef)


def _add_term(terms: dict, key, value: float) -> None:
    """terms[key] += value, dropping the term when the sum is exactly zero."""
    total = terms.get(key, 0.0) + value
    if total == 0.0:
        terms.pop(key, None)
    else:
        terms[key] = total


class _Poly:
    """Exact sparse polynomial in state symbols y_k and coefficient symbols c_l.

    ``terms`` maps ``(y_monomial, c_monomial)`` (two sorted index tuples) to a float factor.
    Supports ``+ - *`` with other polynomials, Python/numpy scalars and 0-d object arrays (what
    ``a[..., k]`` returns for a 1-d object array), which is all the model kernels use.
    """

    __slots__ = ("terms",)
    __array_priority__ = 1000.0

    def __init__(self, terms: dict):
        self.terms = terms

    @staticmethod
    def lift(other) -> "_Poly":
        if isinstance(other, np.ndarray):
            if other.ndim != 0:
                raise TypeError("array operand in symbolic evaluation")
            other = other.item()
        if isinstance(other, _Poly):
            return other
        if isinstance(other, (bool, np.bool_)) or not isinstance(other, (int, float, np.number)):
            raise TypeError(f"non-numeric operand {type(other).__name__} in symbolic evaluation")
        value = float(other)
        return _Poly({((), ()): value} if value != 0.0 else {})

    def __add__(self, other):
        o = _Poly.lift(other)
        out = dict(self.terms)
        for k, v in o.terms.items():
            _add_term(out, k, v)
        return _Poly(out)

    __radd__ = __add__

    def __neg__(self):
        return _Poly({k: -v for k, v in self.terms.items()})

    def __pos__(self):
        return self

    def __sub__(self, other):
        return self + (-_Poly.lift(other))

    def __rsub__(self, other):
        return _Poly.lift(other) + (-self)

    def __mul__(self, other):
        o = _Poly.lift(other)
        out: dict = {}
        for (ya, ca), v in self.terms.items():
            for (yb, cb), w in o.terms.items():
                _add_term(out, (tuple(sorted(ya + yb)), tuple(sorted(ca + cb))), v * w)
        return _Poly(out)

    __rmul__ = __mul__

    def __bool__(self):
        raise TypeError("a branch on a symbolic value: the kernel is not polynomial")

    def _refuse(self, *args, **kwargs):
        raise TypeError("a non-polynomial operation on a symbolic value")

    __truediv__ = __rtruediv__ = __pow__ = __rpow__ = __abs__ = __float__ = _refuse
    __lt__ = __le__ = __gt__ = __ge__ = _refuse


@jitable
def monomial_values_into(coef, term_slot, term_factor, term_coef, out):
    """Numeric monomial coefficients a_{i,gamma}(coef) of a :class:`PolynomialDrift`.

    Parameters
    ----------
    coef : ndarray (n_coef,)
        Packed coefficient vector (units of its blocks, :func:`model.coefficient_offsets`).
    term_slot, term_factor, term_coef : ndarray
        :attr:`PolynomialDrift.term_slot`, ``term_factor``, ``term_coef``.
    out : ndarray (n_slots,)
        Filled: ``out[s]`` is the coefficient of monomial ``slots[s]`` (component, monomial).
    """
    for s in range(out.shape[0]):
        out[s] = 0.0
    for t in range(term_slot.shape[0]):
        v = term_factor[t]
        for w in range(term_coef.shape[1]):
            k = term_coef[t, w]
            if k >= 0:
                v *= coef[k]
        out[term_slot[t]] += v


def monomial_power(y: np.ndarray, mono: tuple[int, ...]) -> np.ndarray:
    """Y^mono for ``y`` of shape (..., n): the product of the indexed entries (1 for ())."""
    out = np.ones(np.shape(y)[:-1])
    for k in mono:
        out = out * y[..., k]
    return out


@dataclass(frozen=True)
class PolynomialDrift:
    """Sparse polynomial form of a drift kernel ``kernel(y, coef, out)``.

    Attributes
    ----------
    n_states : int
        Length n of the state Y.
    n_coef : int
        Length of the packed coefficient vector.
    slots : tuple of (int, tuple of int)
        (component i, monomial gamma) of every coefficient a_{i,gamma}, sorted; the monomial
        is a sorted tuple of state indices.
    degree : int
        Largest total degree of a monomial.
    term_slot : ndarray (n_terms,) of int64
        Slot of each coefficient term.
    term_factor : ndarray (n_terms,)
        Numeric factor of each term.
    term_coef : ndarray (n_terms, 3) of int64
        Indices into ``coef`` whose product multiplies the factor (-1: unused).
    name : str
        Name of the kernel (messages).
    """

    n_states: int
    n_coef: int
    slots: tuple
    degree: int
    term_slot: np.ndarray
    term_factor: np.ndarray
    term_coef: np.ndarray
    name: str = "drift"

    @classmethod
    def from_kernel(cls, kernel: Callable, n_states: int, n_coef: int) -> "PolynomialDrift":
        """Extract the exact polynomial structure of ``kernel(y, coef, out)`` symbolically.

        Parameters
        ----------
        kernel : callable
            A drift kernel in the style of :func:`model.drift_into`: plain Python, ``a[..., k]``
            indexing, ``+ - *`` only; it fills ``out`` (n_states,) and may return it.
        n_states, n_coef : int
            Lengths of the state and of the coefficient vector.

        Raises
        ------
        ParameterError
            If the kernel is not a polynomial in (Y, coef).
        """
        name = getattr(kernel, "__qualname__", repr(kernel))
        y = np.empty(n_states, dtype=object)
        for k in range(n_states):
            y[k] = _Poly({((k,), ()): 1.0})
        c = np.empty(n_coef, dtype=object)
        for k in range(n_coef):
            c[k] = _Poly({((), (k,)): 1.0})
        out = np.empty(n_states, dtype=object)
        out[:] = 0.0
        try:
            kernel(y, c, out)
            comps = [_Poly.lift(out[i]) for i in range(n_states)]
        except TypeError as exc:
            raise ParameterError(
                f"drift kernel {name} is not a polynomial in the state and the coefficients "
                f"({exc}); the moment closure needs + - * only") from None
        entries: dict = {}
        for i, p in enumerate(comps):
            for (ym, cm), v in p.terms.items():
                if len(cm) > _MAX_COEF_FACTORS:
                    raise ParameterError(
                        f"drift kernel {name}: a term multiplies {len(cm)} coefficients; "
                        f"at most {_MAX_COEF_FACTORS} are supported")
                entries.setdefault((i, ym), []).append((v, cm))
        slots = tuple(sorted(entries, key=lambda s: (s[0], len(s[1]), s[1])))
        slot_of = {s: k for k, s in enumerate(slots)}
        rows = [(slot_of[s], v, cm) for s in slots for v, cm in entries[s]]
        term_slot = np.array([r[0] for r in rows], dtype=np.int64)
        term_factor = np.array([r[1] for r in rows], dtype=float)
        term_coef = np.full((len(rows), _MAX_COEF_FACTORS), -1, dtype=np.int64)
        for t, (_, _, cm) in enumerate(rows):
            term_coef[t, :len(cm)] = cm
        degree = max((len(s[1]) for s in slots), default=0)
        return cls(n_states=n_states, n_coef=n_coef, slots=slots, degree=degree,
                   term_slot=term_slot, term_factor=term_factor, term_coef=term_coef,
                   name=name)

    @property
    def n_slots(self) -> int:
        """Number of (component, monomial) coefficients."""
        return len(self.slots)

    def monomial_values(self, coef) -> np.ndarray:
        """a_{i,gamma}(coef) for every slot, shape (n_slots,)."""
        coef = np.asarray(coef, dtype=float)
        if coef.shape != (self.n_coef,):
            raise ParameterError(f"coef has shape {coef.shape}; {self.name} needs "
                                 f"({self.n_coef},)")
        out = np.empty(self.n_slots)
        monomial_values_into(coef, self.term_slot, self.term_factor, self.term_coef, out)
        return out

    def evaluate(self, y, coef) -> np.ndarray:
        """The drift from the table: sum_gamma a_{i,gamma}(coef) Y^gamma, ``y`` (..., n)."""
        y = np.asarray(y, dtype=float)
        a = self.monomial_values(coef)
        out = np.zeros(y.shape[:-1] + (self.n_states,))
        for s, (i, mono) in enumerate(self.slots):
            out[..., i] += a[s] * monomial_power(y, mono)
        return out

    def support(self, component: int) -> tuple[tuple[int, ...], ...]:
        """Monomials present in drift component ``component``."""
        return tuple(m for i, m in self.slots if i == component)

    def pruned(self, coef_samples, *, rel: float = 1e-12) -> "PolynomialDrift":
        """The drift without the monomials whose coefficient cancels to rounding.

        A slot is dropped when, at every coefficient vector in ``coef_samples`` (k, n_coef),
        |a_{i,gamma}| <= rel * sum_terms |f_term prod coef| (its terms cancel, as the rope's
        cubic hardening and the car's relief of it do in :mod:`building_sway.moments.car_frame`).
        The samples should span the coefficients the drift will see (e.g. points along the
        travel profile).
        """
        samples = np.atleast_2d(np.asarray(coef_samples, dtype=float))
        keep = np.zeros(self.n_slots, dtype=bool)
        for c in samples:
            prod = self.term_factor.copy()
            for w in range(self.term_coef.shape[1]):
                idx = self.term_coef[:, w]
                prod = np.where(idx >= 0, prod * c[np.maximum(idx, 0)], prod)
            value = np.zeros(self.n_slots)
            mag = np.zeros(self.n_slots)
            np.add.at(value, self.term_slot, prod)
            np.add.at(mag, self.term_slot, np.abs(prod))
            keep |= np.abs(value) > rel * mag
        new_index = -np.ones(self.n_slots, dtype=np.int64)
        new_index[keep] = np.arange(int(np.count_nonzero(keep)))
        rows = keep[self.term_slot]
        slots = tuple(s for s, k in zip(self.slots, keep) if k)
        return PolynomialDrift(n_states=self.n_states, n_coef=self.n_coef, slots=slots,
                               degree=max((len(s[1]) for s in slots), default=0),
                               term_slot=new_index[self.term_slot[rows]],
                               term_factor=self.term_factor[rows],
                               term_coef=self.term_coef[rows], name=self.name + " (pruned)")
